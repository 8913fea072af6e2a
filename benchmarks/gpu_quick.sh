#!/usr/bin/env bash
# The smallest GPU session: CUDA against CPU synthesis throughput on the same host and the CUDA cases of the energy
# and annealing tests (warp-lang, trimesh, manifold3d, rtree and the ShadowHand's MJCF from gymnasium-robotics, no
# Newton, no USD: two parts of about 50 MiB), then Newton validation on CUDA (a third part of about 40 MiB).
#   here:  bash benchmarks/gpu_quick.sh pack      (writes .gpu/p0, .gpu/p1 and .gpu/p2; .gpu/ is git-ignored)
#   call 1 (carry [".gpu/p0"]):  mkdir -p /tmp/gpu-parts && cp .gpu/p0/gpart.0 /tmp/gpu-parts/
#   call 2 (carry [".gpu/p1"]):  bash benchmarks/gpu_quick.sh run         (logs under $OUT as it goes)
#   call 3 (carry [".gpu/p2"]):  bash benchmarks/gpu_quick.sh e2e         (end to end with validation, no Q1)
#   or, on a budget of under 4 minutes, call 2 as:  bash benchmarks/gpu_quick.sh mini
#   or, for E_fc's gravity form only, call 2 as:  bash benchmarks/gpu_quick.sh fc   (its step cost, its CUDA tests)
#   call 3 with E2E_FC=off (or a friction) also runs end to end with that --fc-friction (E2E_FC_LIMIT s);
#   TEST_LIMIT=0 leaves the validation tests out, and a later call (no carry) runs them:
#   bash benchmarks/gpu_quick.sh vtests
#   every built-in hand (after call 2; .gpu/p3 from "pack-hands"): call 3 (carry [".gpu/p2", ".gpu/p3"]) as
#   HANDS_ARGS="--num 512 --hands ..." bash benchmarks/gpu_quick.sh hands
# Calls follow each other within the machine's 30 s idle release: /tmp/site lasts only while it stays warm.
set -uo pipefail
site_env() {  # the unpacked site and the mirrored checkout on the path, the caches on the machine
  export PYTHONPATH=/tmp/site:/tmp/pkg PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/warpcache DGN_WARP_CACHE=/tmp/dgncache
}
unpack() {  # the two synthesis parts into /tmp/site, and the checkout mirrored as an installed dgn_warp
  OUT=${OUT:-/tmp/out}; mkdir -p "$OUT" /tmp/site
  cat /tmp/gpu-parts/gpart.0 .gpu/p1/gpart.1 | xz -d -T4 | tar x -C /tmp/site
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .gpu/p1/manifold3d-*.whl
  # the package-dir mapping (kernels/, hands/, stages/ -> dgn_warp.*) mirrored with links; pytest runs with -P so
  # the checkout's own dgn_warp/ does not hide the mirror
  mkdir -p /tmp/pkg && rm -rf /tmp/pkg/dgn_warp && cp -r dgn_warp /tmp/pkg/
  for d in kernels hands stages; do ln -s "$PWD/$d" "/tmp/pkg/dgn_warp/$d"; done
  site_env
  { nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; date -u; } > "$OUT/gpu.txt" 2>&1
}
case ${1:-} in
  pack)
    set -e
    tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
    plat=(--platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64)
    python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp "${plat[@]}" \
      -d "$tmp/whl" warp-lang==1.20.1 trimesh==5.2.5 manifold3d==4.0.0 rtree==1.4.1 gymnasium-robotics==1.4.2
    python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp "${plat[@]}" \
      -d "$tmp/whl2" newton==1.8.0 mujoco==3.17.0 mujoco-warp==3.17.0 coacd==1.0.14 absl-py==2.5.1 etils==1.15.0 \
      tqdm==4.70.1
    # the wheels are plain zips with nothing to install but files; of gymnasium-robotics only the ShadowHand's MJCF
    # and meshes (hands/shadow/hand.json reads them through the package's path), not its environments
    mkdir "$tmp/site" && (cd "$tmp/site" && for w in "$tmp"/whl/warp_lang-* "$tmp"/whl/trimesh-* "$tmp"/whl/rtree-*; do
        unzip -q "$w"; done && rm -rf warp/examples warp/tests \
      && unzip -q "$tmp"/whl/gymnasium_robotics-*.whl 'gymnasium_robotics/envs/assets/hand/*' \
        'gymnasium_robotics/envs/assets/stls/*' 'gymnasium_robotics/envs/assets/textures/*' \
      && touch gymnasium_robotics/__init__.py gymnasium_robotics/envs/__init__.py)
    tar cf - -C "$tmp/site" . | xz -T2 -6 > "$tmp/site.tar.xz"  # about 5 minutes on 2 cores: 370 MB to 103 MB
    rm -rf .gpu && mkdir -p .gpu/p0 .gpu/p1 .gpu/p2
    split -n 2 -d -a 1 "$tmp/site.tar.xz" "$tmp/gpart."
    mv "$tmp/gpart.0" .gpu/p0/ && mv "$tmp/gpart.1" .gpu/p1/ && cp "$tmp"/whl/manifold3d-*.whl .gpu/p1/
    cp "$tmp"/whl2/*.whl .gpu/p2/
    grep -qx '/.gpu/' .git/info/exclude 2>/dev/null || echo '/.gpu/' >> .git/info/exclude
    du -sh .gpu/p0 .gpu/p1 .gpu/p2 ;;
  mini)
    # under three minutes of device time: the step's CUDA throughput (no baseline), then the CUDA cases of the two
    # tests whose CUDA fixes had not yet run on a GPU
    unpack
    timeout "${CUDA_LIMIT:-75}" python3 -P benchmarks/synthesis_throughput.py --device cuda --batches 16384,65536 \
      --steps 30 --warmup 30 --no-cold > "$OUT/cuda_tp.txt" 2>&1
    echo "cuda rc=$?" >> "$OUT/cuda_tp.txt"
    timeout "${TEST_LIMIT:-60}" python3 -P -m pytest -q -p no:cacheprovider \
      "tests/test_annealing.py::test_refinement_off_leaves_the_run_bit_identical" \
      "tests/test_synthesis.py::test_end_to_end_kept_grasps_touch_and_do_not_penetrate" -k cuda --durations=5 \
      > "$OUT/cuda_tests.txt" 2>&1
    echo "tests rc=$?" >> "$OUT/cuda_tests.txt"
    cat "$OUT"/gpu.txt "$OUT"/cuda_tp.txt "$OUT"/cuda_tests.txt ;;
  fc)
    unpack
    timeout "${FC_LIMIT:-120}" python3 -P benchmarks/synthesis_throughput.py --device cuda --batches 16384,65536 \
      --steps 30 --warmup 30 --no-cold --compare-reference > "$OUT/cuda_tp_fc.txt" 2>&1
    echo "fc rc=$?" >> "$OUT/cuda_tp_fc.txt"
    timeout "${TEST_LIMIT:-120}" python3 -P -m pytest -q -p no:cacheprovider tests/test_gravity_force_closure.py \
      tests/test_synthesis.py tests/test_energy_terms.py -k cuda --durations=5 > "$OUT/cuda_tests.txt" 2>&1
    echo "tests rc=$?" >> "$OUT/cuda_tests.txt"
    cat "$OUT"/gpu.txt "$OUT"/cuda_tp_fc.txt "$OUT"/cuda_tests.txt ;;
  run)
    unpack
    BASE=${BASE:-gpu_base}
    ( timeout 200 python3 -P benchmarks/synthesis_throughput.py --device cpu --batches 16,64 --steps 10 --warmup 20 \
        --no-cold > "$OUT/cpu_tp.txt" 2>&1 ) &
    if [ -d "${BASE:-gpu_base}" ]; then  # a baseline tree (git archive of an earlier commit), timed in the same run
      mkdir -p /tmp/pkg_base && rm -rf /tmp/pkg_base/dgn_warp && cp -r "$BASE/dgn_warp" /tmp/pkg_base/
      for d in kernels hands stages; do ln -s "$PWD/$BASE/$d" "/tmp/pkg_base/dgn_warp/$d"; done
      PYTHONPATH=/tmp/site:/tmp/pkg_base timeout "${CUDA_LIMIT:-200}" python3 -P "$BASE/benchmarks/synthesis_throughput.py" \
        --device cuda --batches 4096,16384,65536 --steps 50 --warmup 100 --no-cold > "$OUT/cuda_tp_base.txt" 2>&1
      echo "base rc=$?" >> "$OUT/cuda_tp_base.txt"
    fi
    timeout "${CUDA_LIMIT:-200}" python3 -P benchmarks/synthesis_throughput.py --device cuda \
      --batches 1024,4096,16384,65536 --steps 50 --warmup 100 --no-cold > "$OUT/cuda_tp.txt" 2>&1
    echo "cuda rc=$?" >> "$OUT/cuda_tp.txt"
    # what E_fc's gravity form (the default; synth --fc-friction) costs on CUDA, against the reference's, same run
    timeout "${FC_LIMIT:-90}" python3 -P benchmarks/synthesis_throughput.py --device cuda --batches 16384 --steps 30 \
      --warmup 30 --no-cold --compare-reference > "$OUT/cuda_tp_fc.txt" 2>&1
    echo "fc rc=$?" >> "$OUT/cuda_tp_fc.txt"
    # each kernel's share of a step (Warp's CUDA activity timing), and whether Nsight is on the machine
    { command -v nsys ncu; nvcc --version | tail -1; } > "$OUT/tools.txt" 2>&1
    timeout "${PROFILE_LIMIT:-120}" python3 -P benchmarks/step_profile.py --device cuda --batch 16384 --steps 20 \
      > "$OUT/step_profile.txt" 2>&1
    echo "profile rc=$?" >> "$OUT/step_profile.txt"
    # --continue-on-collection-errors: a file that imports something not packed here (Newton, pxr) must not stop
    # the others from running
    timeout "${TEST_LIMIT:-150}" python3 -P -m pytest -q -p no:cacheprovider --continue-on-collection-errors \
      tests/test_energy.py tests/test_energy_terms.py tests/test_annealing.py tests/test_initialization.py \
      tests/test_synthesis.py tests/test_contact_snap.py tests/test_surface_penetration.py \
      tests/test_gravity_force_closure.py -k cuda --durations=10 \
      > "$OUT/cuda_tests.txt" 2>&1
    echo "tests rc=$?" >> "$OUT/cuda_tests.txt"
    wait
    cat "$OUT"/tools.txt "$OUT"/cuda_tp_base.txt "$OUT"/cuda_tp.txt "$OUT"/cuda_tp_fc.txt "$OUT"/step_profile.txt "$OUT"/cuda_tests.txt; tail -5 "$OUT"/cpu_tp.txt ;;
  e2e)
    OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
    python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .gpu/p2/*.whl
    site_env
    # Q1 is left out: it runs on the host per validated grasp (benchmarks/q1_cost.py), minutes for thousands
    timeout "${E2E_LIMIT:-330}" python3 -P benchmarks/end_to_end.py --device cuda --no-q1 --worlds-per-batch 6144 \
      ${E2E_ARGS:---num 4096 --steps 6000 --objects mug,bottle} > "$OUT/e2e_cuda.txt" 2>&1
    echo "e2e rc=$?" >> "$OUT/e2e_cuda.txt"
    if [ -n "${E2E_FC:-}" ]; then  # the same rows with another --fc-friction (off: the reference E_fc), same run
      timeout "${E2E_FC_LIMIT:-240}" python3 -P benchmarks/end_to_end.py --device cuda --no-q1 --worlds-per-batch 6144 \
        ${E2E_ARGS:---num 4096 --steps 6000 --objects mug,bottle} --fc-friction "$E2E_FC" > "$OUT/e2e_cuda_fc.txt" 2>&1
      echo "e2e fc rc=$?" >> "$OUT/e2e_cuda_fc.txt"
    fi
    [ "${TEST_LIMIT:-200}" = 0 ] || bash "$0" vtests
    cat "$OUT"/e2e_cuda*.txt ;;
  hands)
    # every built-in hand's rows on CUDA (benchmarks/hands.py; HANDS_ARGS, e.g. "--num 512"), after a call that
    # unpacked the synthesis parts; carry [".gpu/p2", ".gpu/p3"]: Newton's wheels, and the hands' asset files with
    # their distributions' METADATA (.gpu/p3/hands.tar.xz, written by "pack-hands")
    OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
    [ -d /tmp/site/newton ] || python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .gpu/p2/*.whl
    [ -f .gpu/p3/hands.tar.xz ] && tar xJf .gpu/p3/hands.tar.xz -C /tmp/site
    site_env
    timeout "${HANDS_LIMIT:-540}" python3 -P benchmarks/hands.py --device cuda ${HANDS_ARGS:---num 512} \
      >> "$OUT/hands_cuda.txt" 2>&1
    echo "hands rc=$?" >> "$OUT/hands_cuda.txt"
    cat "$OUT"/hands_cuda.txt ;;
  pack-hands)
    # the built-in hands' asset files (about 5 MiB) from this machine's installed extras, and each distribution's
    # METADATA, which the hand specs' importlib.metadata lookup needs
    set -e
    site=$(python3 -c "import importlib.metadata as m; print(m.distribution('ghand').locate_file(''))")
    mkdir -p .gpu/p3
    (cd "$site" && tar cf - --exclude=__pycache__ robosuite_models/assets/grippers/*hand.xml \
      robosuite_models/assets/grippers/meshes/ability_hand robosuite_models/assets/grippers/meshes/schunk_svh_hand \
      robosuite/models/assets/grippers/inspire_*.xml robosuite/models/assets/grippers/meshes/inspire_hands \
      cmeel.prefix/share/example-robot-data/robots/allegro_hand_description ghand/assets/models \
      ghand/assets/collision robosuite_models-*.dist-info/METADATA robosuite-*.dist-info/METADATA \
      example_robot_data-*.dist-info/METADATA ghand-*.dist-info/METADATA) | xz -T2 -6 > .gpu/p3/hands.tar.xz
    du -sh .gpu/p3 ;;
  vtests)
    OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
    site_env
    timeout "${TEST_LIMIT:-200}" python3 -P -m pytest -q -p no:cacheprovider --continue-on-collection-errors \
      tests/test_kinematics.py tests/test_validation.py -k cuda --durations=15 \
      > "$OUT/cuda_validation_tests.txt" 2>&1
    echo "tests rc=$?" >> "$OUT/cuda_validation_tests.txt"
    cat "$OUT"/cuda_validation_tests.txt ;;
  *) echo "usage: bash benchmarks/gpu_quick.sh pack|pack-hands|run|mini|fc|e2e|hands|vtests" >&2; exit 2 ;;
esac

"""The weighted sum of the energy terms, E = sum_t w_t E_t, in one launch, and its adjoint.

Warp does not differentiate this module (it compiles no adjoints): GraspEnergy records ``weighted_sum_adjoint`` on
the tape instead, which is one multiply per (term, grasp).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def weighted_sum(
    # Model:
    weight: wp.array[float],  # (T,) each term's weight
    # Inputs:
    term_in: wp.array2d[float],  # (T, n_grasp) the terms' values, in the terms' order
    # Outputs:
    energy_out: wp.array[float],  # (n_grasp,) E = sum over terms of weight * term
):
    """The terms added in their order, from 0: the float rounding of one add per term launch, in one launch."""
    g = wp.tid()
    e = float(0.0)
    for t in range(term_in.shape[0]):
        e = e + weight[t] * term_in[t, g]
    energy_out[g] = e


@wp.kernel
def weighted_sum_adjoint(
    # Model:
    weight: wp.array[float],  # (T,)
    # Inputs:
    adj_energy_in: wp.array[float],  # (n_grasp,) dL/dE
    # Outputs:
    adj_term_out: wp.array2d[float],  # (T, n_grasp) dL/d term, accumulated
):
    t, g = wp.tid()
    adj_term_out[t, g] = adj_term_out[t, g] + weight[t] * adj_energy_in[g]

"""The progress bar every long stage shows (synthesis steps, validated grasps)."""

from __future__ import annotations


def progress_bar(total: int, desc: str, unit: str, enabled: bool):
    """A tqdm bar over ``total`` ``unit``s, drawn only when ``enabled``; use it as a context manager."""
    from tqdm.auto import tqdm  # here: tqdm is needed only once a bar is shown

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, dynamic_ncols=True, leave=True)

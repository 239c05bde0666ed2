"""``ViewImage``: the array ``render_view`` returns, which a notebook shows as a picture."""

from __future__ import annotations

import numpy as np


class ViewImage(np.ndarray):
    """A camera view: a float32 ``(h, w, 3)`` linear HDR NumPy array (row 0 at the top) that
    Jupyter displays tone-mapped (``_repr_png_``). Everything else is plain ``ndarray``
    behaviour; ``np.asarray(view)`` drops the type."""

    def _repr_png_(self) -> bytes | None:
        if self.ndim != 3 or self.shape[-1] != 3 or min(self.shape[:2]) < 1:
            return None  # a slice that is no longer a picture
        from ..io.preview import png_bytes

        return png_bytes(np.asarray(self, dtype=np.float32))

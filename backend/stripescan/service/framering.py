"""A ring of image slots in shared memory: the scan process's frames to the service.

The scan process writes frame ``k`` into slot ``k % slots`` and never waits: the
service copies a frame out while it is still there (a sequence number per slot, read
before and after the copy, says whether it was overwritten meanwhile). Records and
events go by a queue (:mod:`stripescan.service.scanhost`); only the pixels go here.
"""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np
import numpy.typing as npt

DEFAULT_SLOTS = 16
"""Slots of the ring: at 200 frames a second a frame stays 80 ms."""
WRITING = -1
"""A slot's sequence number while it is written."""


class FrameRing:
    """``slots`` images of (height, width) uint8 and their frame numbers, shared.

    Args:
        shape: (height, width) of a frame, px.
        slots: how many frames the ring holds.
        name: the shared memory block to attach to (None: create one).
    """

    def __init__(self, shape: tuple[int, int], slots: int = DEFAULT_SLOTS, *,
                 name: str | None = None) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        self.slots = int(slots)
        frame_bytes = self.shape[0] * self.shape[1]
        size = 8 * self.slots + frame_bytes * self.slots
        self._owner = name is None
        self.shm = shared_memory.SharedMemory(name=name, create=name is None, size=size)
        buf = self.shm.buf
        self._seq: npt.NDArray[np.int64] = np.ndarray((self.slots,), np.int64, buf, 0)
        self._images: npt.NDArray[np.uint8] = np.ndarray((self.slots, *self.shape), np.uint8,
                                                         buf, 8 * self.slots)
        if self._owner:
            self._seq[:] = WRITING

    @property
    def name(self) -> str:
        return self.shm.name

    def fits(self, image: npt.NDArray[np.uint8]) -> bool:
        return image.shape == self.shape and image.dtype == np.uint8

    def write(self, index: int, image: npt.NDArray[np.uint8]) -> None:
        """Frame ``index`` into its slot (the writer's side; never waits)."""
        slot = index % self.slots
        self._seq[slot] = WRITING
        self._images[slot] = image
        self._seq[slot] = index

    def read(self, index: int) -> npt.NDArray[np.uint8] | None:
        """A copy of frame ``index``; None when its slot holds another frame by now."""
        slot = index % self.slots
        if self._seq[slot] != index:
            return None
        image = self._images[slot].copy()
        return image if self._seq[slot] == index else None

    def close(self) -> None:
        """Detach (and remove the block, on the side that made it)."""
        del self._seq, self._images
        self.shm.close()
        if self._owner:
            self.shm.unlink()

"""stripescan: a scanning workstation for line structured light sensors.

Implements and extends Zhou et al., "Real-Time Stripe Width Computation Using
Back Propagation Neural Network for Adaptive Control of Line Structured Light
Sensors", Sensors 2020, 20(9), 2618.
"""

import os

from stripescan.imageheader import MAX_PIXELS, MAX_SIDE_PX

__version__ = "0.1.0"

# OpenCV's own limits on a decoded image, a second wall behind the header checks of
# stripescan.imageio. OpenCV reads them once, when cv2 is first imported, so they are
# set here, before any module of the package imports cv2; a value already in the
# environment is kept. (Writing them is the one use of os.environ outside Settings.)
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(MAX_PIXELS))
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_WIDTH", str(MAX_SIDE_PX))
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_HEIGHT", str(MAX_SIDE_PX))

"""stripescan: a scanning workstation for line structured light sensors.

Implements and extends Zhou et al., "Real-Time Stripe Width Computation Using
Back Propagation Neural Network for Adaptive Control of Line Structured Light
Sensors", Sensors 2020, 20(9), 2618.
"""

__version__ = "0.1.0"

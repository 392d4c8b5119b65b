"""The design-model interface: what model-based controllers (Kalman filter, NMPC) need of a plant model.

A design model describes a free-floating satellite: a rigid hub with attitude and rate, elastic modal
coordinates of its appendages, PZT actuators and sensors and reaction wheels. `flexsat.plant.rom.CoupledROM`
implements it; the controllers (controllers/control_model.py, controllers/estimator.py) use nothing else, so
any model with these members (an identified model, a ROM with other modes) can be designed on.

State x (layout slices, SI units): quaternion q (4, scalar first, body -> inertial), modal coordinates W (n_q)
[kg^0.5 m for mass-normalised modes], body rate omega (3) [rad/s], modal rates dW/dt (n_q), wheel momentum h_w
(3) [N m s], plus whatever else the model carries (hub position and velocity in the ROM); `layout.size` is the
length of x. Inputs u = [V (n_pzt) [V], tau_w (3) [N m]], n_u = n_pzt + 3; disturbances d (n_d) in port order
(flexsat.core.ports), of which `force_ports` are point forces [N] and `load_ports` distributed-load amplitudes
[N/m] (the rest hub torques [N m]).

Continuous dynamics and their linearisation, `linearize(x, u, d)`:

    dx/dt = f(x, u, d),    returns (f, A, B, E) = (f, df/dx, df/du, df/dd) at (x, u, d)  (d = None: d = 0)

exact Jacobians (not finite differences) in the units of x, u and d. f is affine in u and d for a fixed x, so
B and E do not depend on the u, d given.

Outputs (noise-free), linear in the modal coordinates:

    PZT sensor voltages  s = S W + D_r V_held   [V]   S = `sensor_matrix` (n_pzt, n_q) [V per unit W],
                                                      D_r = `sensor_feedthrough` (n_pzt, n_pzt) [V/V], the
                                                      quasi-static response of the modes the model leaves out
                                                      to the voltages held over the last sample
    tip deflections      w_tip = T W             [m]  T = `tip_matrix` (n_beams, n_q)

`modal_omega` (n_q,) [rad/s] are the modes' natural frequencies (used to scale the modal coordinates).

Discretisation (what the controllers do with the linearisation): zero-order hold of the inputs over one sample
dt, `zero_order_hold` below,

    x(k+1) = Ad x(k) + Bd u(k),   Ad = exp(A dt),   Bd = int_0^dt exp(A s) ds B,

exact for the linear model, with an affine term c carried as an extra constant input column.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from scipy.linalg import expm


@runtime_checkable
class DesignStateLayout(Protocol):
    """Where the controller-relevant parts sit in the design model's state vector x."""

    size: int                 # len(x)
    quaternion: slice         # q (4), scalar first
    modal: slice              # W (n_q)
    rate: slice               # omega (3) [rad/s], body components
    modal_rate: slice         # dW/dt (n_q)
    wheel_momentum: slice     # h_w (3) [N m s], body components


@runtime_checkable
class DesignModel(Protocol):
    """A plant model that controllers can be designed on (see the module docstring for equations and units)."""

    n_q: int                            # modal coordinates
    n_pzt: int                          # PZT patches (each an actuator and a sensor)
    n_u: int                            # inputs: n_pzt voltages + 3 wheel torques
    n_d: int                            # disturbance inputs, port order
    layout: DesignStateLayout
    modal_omega: np.ndarray             # (n_q,) [rad/s]
    sensor_matrix: np.ndarray           # (n_pzt, n_q) [V per unit W]
    sensor_feedthrough: np.ndarray      # (n_pzt, n_pzt) [V/V]
    tip_matrix: np.ndarray              # (n_beams, n_q) [m per unit W]
    force_ports: list[int]              # indices in d of the point forces [N]
    load_ports: list[int]               # indices in d of the distributed loads [N/m]

    def linearize(self, x, u, d=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(f, A, B, E): dx/dt = f(x, u, d) and its exact Jacobians df/dx, df/du, df/dd."""
        ...


def zero_order_hold(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation over dt [s]: Ad = exp(A dt), Bd = int_0^dt exp(A s) ds B, from one matrix
    exponential of the block matrix [[A, B], [0, 0]] dt (Van Loan)."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    e = expm(aug * dt)
    return e[:n, :n], e[:n, n:]

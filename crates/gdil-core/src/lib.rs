//! gdil-core: the numerical kernels of GD-IL (see `GDIL-SPEC.md`).
//!
//! Every kernel takes plain slices / nalgebra types and returns
//! [`Result<_, GdilError>`]; nothing here depends on Python. Matrices that
//! cross the API as slices are **row-major** (numpy order), `n × d`.
//!
//! Modules, one concept each:
//! - [`gmm`]: Gaussian mixture fitted by EM (spec §3.2, Eqs. 2–12, 14–15)
//! - [`gmr`]: Gaussian mixture regression (spec §4.5, Eqs. 42–48)
//! - [`dtw`]: dynamic time warping and multi-demonstration alignment (spec §4.2, Eqs. 28–30)
//! - [`dmp`]: discrete DMP with GMR/LWR forcing term (spec §4.3–4.7, Eqs. 31–50)
//! - [`kinematics`]: serial chain, FK, Jacobian, CRBA mass matrix (spec §4.8 Eq. 51, §3.5)
//! - [`image`]: per-pixel passes of the organised-image segmentation (box smoothing, normals,
//!   depth jumps, creases, colour edges), bit for bit the numpy/scipy code they replace
//! - [`ik`]: damped-least-squares inverse kinematics (spec §3.5, §10)
//! - [`manipulability`]: dynamic manipulability D (spec §3.5, Eq. 26) and variants
//! - [`panda`]: built-in Franka Panda chain for Rust tests and benches
//! - [`posture`]: start postures scored by DLS continuations of nominal tasks (the loop's
//!   look posture; early exit of refused starts)
//! - [`pso`]: adaptive PSO and the waypoint pose optimiser (spec §4.8, Eqs. 52–54)
//! - [`self_motion`]: segment self-motion Stage-2 optimisation of a 7-DoF arm (A-PSO over a
//!   Bernstein offset along the self-motion manifold; D of Eq. 26)
//! - [`regions`]: a label image's bounding boxes, counted label pairs, contacts and border rings
//! - [`timing`]: velocity, acceleration and jerk of a piecewise B-spline joint curve against
//!   the limits (the 1 kHz check of the time scaling), bit for bit scipy's evaluation

pub mod check;
pub mod error;
pub mod interrupt;

pub mod dmp;
pub mod dtw;
pub mod gmm;
pub mod gmr;
pub mod ik;
pub mod image;
pub mod kinematics;
pub mod lwr;
pub mod manipulability;
pub mod panda;
pub mod posture;
pub mod pso;
pub mod regions;
pub mod self_motion;
pub mod timing;

pub use error::{GdilError, Result};
pub use interrupt::Interrupt;

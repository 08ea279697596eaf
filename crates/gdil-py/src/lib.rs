//! pyo3 glue for `gdil._core`. One file per concept; each exposes its
//! classes/functions to the module through a `register` function. All
//! numerical work happens in `gdil-core`; this crate converts arrays, checks
//! shapes, releases the GIL and maps errors.

mod convert;
mod errors;

mod dmp;
mod dtw;
mod gmm;
mod gmr;
mod image;
mod posture;
mod pso;
mod robot;
mod self_motion;
mod timing;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    gmm::register(m)?;
    gmr::register(m)?;
    dtw::register(m)?;
    dmp::register(m)?;
    robot::register(m)?;
    pso::register(m)?;
    posture::register(m)?;
    timing::register(m)?;
    self_motion::register(m)?;
    image::register(m)?;
    Ok(())
}

//! Picking a burn device by name, so the CLI and experiments run the same code on the CPU
//! (default) or on a GPU backend compiled in with a cargo feature.

use burn::tensor::Device;

use crate::error::{ModelError, Result};

/// Device names this build accepts.
pub fn available_devices() -> Vec<&'static str> {
    let mut v = vec!["cpu"];
    if cfg!(feature = "ndarray") {
        v.push("ndarray");
    }
    if cfg!(feature = "wgpu") {
        v.push("wgpu");
    }
    if cfg!(feature = "cuda") {
        v.push("cuda[:N]");
    }
    v
}

/// `cpu` (burn's flex backend), `ndarray` (feature `ndarray`), `wgpu` (feature `wgpu`, the
/// default adapter) or `cuda` / `cuda:N` (feature `cuda`).
pub fn device(name: &str) -> Result<Device> {
    let (kind, index) = match name.split_once(':') {
        Some((k, i)) => (
            k,
            i.parse::<usize>()
                .map_err(|_| unknown(name, "the device index must be a number"))?,
        ),
        None => (name, 0),
    };
    if kind != "cuda" && name.contains(':') {
        return Err(unknown(name, "only cuda devices take an index"));
    }
    match kind {
        "cpu" | "flex" => Ok(Device::flex()),
        #[cfg(feature = "ndarray")]
        "ndarray" =>
        {
            #[allow(deprecated)]
            Ok(Device::ndarray())
        }
        #[cfg(feature = "wgpu")]
        "wgpu" => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
        #[cfg(feature = "cuda")]
        "cuda" => Ok(Device::cuda(index)),
        _ => {
            let _ = index;
            Err(unknown(name, "not a device of this build"))
        }
    }
}

fn unknown(name: &str, why: &str) -> ModelError {
    ModelError::Device(format!(
        "device {name:?}: {why}; this build offers {} (GPU backends need the crate's `wgpu` or \
         `cuda` feature)",
        available_devices().join(", ")
    ))
}

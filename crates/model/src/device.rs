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
/// default adapter) or `cuda` / `cuda:N` (feature `cuda`). Picking the CPU also calls
/// [`keep_freed_memory`].
pub fn device(name: &str) -> Result<Device> {
    if name.contains(',') {
        return Err(unknown(
            name,
            "several devices only train (`energymap train --device cuda:0,cuda:1`)",
        ));
    }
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

/// Devices to train on, comma-separated (`cuda:0,cuda:1`): each takes a shard of every batch
/// ([`crate::Trainer::with_data_parallel`]); the first holds the weights and the optimiser.
pub fn devices(names: &str) -> Result<Vec<Device>> {
    names.split(',').map(|n| device(n.trim())).collect()
}

/// Makes glibc's allocator keep freed memory for reuse instead of returning it to the system.
///
/// Every CPU tensor op allocates its output afresh; activations are megabytes, above glibc's
/// mmap threshold, so each one was mapped, page-faulted in zeroed and unmapped again (with
/// TLB shootdowns on both cores): 14 % of a training step's samples were in the kernel.
/// Serving them from the heap instead trains about 20 % more images/s at widths 16 and 32
/// (19 and 21 %; inference 22 and 26 %) with the same peak memory (docs/performance.md, the network's
/// speed section). A process-wide setting is the application's to make: the binaries and
/// examples call it first thing in `main`; the library never does. Idempotent; it does nothing
/// where the C library is not glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // SAFETY: mallopt only changes allocator parameters; it is safe to call at any time
            // and from any thread, and a refused value leaves the previous one in force.
            unsafe {
                libc::mallopt(libc::M_MMAP_MAX, 0);
                libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
            }
        });
    }
}

fn unknown(name: &str, why: &str) -> ModelError {
    ModelError::Device(format!(
        "device {name:?}: {why}; this build offers {} (GPU backends need the crate's `wgpu` or \
         `cuda` feature)",
        available_devices().join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_lists_name_each_device_and_refuse_unknown_ones() {
        assert_eq!(devices("cpu").unwrap().len(), 1);
        assert_eq!(devices("cpu, cpu").unwrap().len(), 2);
        let e = devices("cpu,tpu").unwrap_err().to_string();
        assert!(e.contains("\"tpu\"") && e.contains("cpu"), "{e}");
        let e = device("cpu,cpu").unwrap_err().to_string();
        assert!(e.contains("several devices only train"), "{e}");
    }
}

//! The pretrained encoder's weights in the project's own format: the pinned PyTorch checkpoint
//! ([`energymap_weights::EFFICIENTNET_LITE0`]) read without torch and converted once to
//! burnpack beside it; later runs read the burnpack and need neither the network nor the
//! PyTorch file.

use std::path::{Path, PathBuf};

use burn::store::{BurnpackStore, ModuleSnapshot};
use burn::tensor::Device;
use energymap_weights::{EFFICIENTNET_LITE0, Network, ensure_files, read_state_dict};

use crate::efficientnet::EfficientNetLite0;
use crate::error::{ModelError, Result};

/// The converted EfficientNet-Lite0 (ImageNet classifier included) in `dir`: read when it is
/// there and whole, else converted from the pinned checkpoint (fetched first when `network`
/// allows). Returns the network and the burnpack's path.
pub fn lite0(
    dir: &Path,
    network: Network,
    device: &Device,
) -> Result<(EfficientNetLite0, PathBuf)> {
    let path = lite0_path(dir);
    if path.is_file()
        && let Ok(net) = read_lite0(&path, device)
    {
        return Ok((net, path));
    }
    let files = ensure_files(&EFFICIENTNET_LITE0, dir, network)?;
    let state = read_state_dict(&files.checkpoint)?;
    let net = EfficientNetLite0::from_state_dict(&state, device)?;
    let mut store =
        BurnpackStore::from_bytes(None).metadata("source", EFFICIENTNET_LITE0.requirement);
    net.save_into(&mut store)
        .map_err(|e| ModelError::Pretrained(format!("converting to {}: {e}", path.display())))?;
    let bytes = store
        .get_bytes()
        .map_err(|e| ModelError::Pretrained(format!("converting to {}: {e}", path.display())))?;
    energymap_formats::io::write_bytes(&path, &bytes)?;
    Ok((net, path))
}

/// The converted network's file in `dir`, made ready as [`lite0`] does.
///
/// Converting and reading draw differently from the device's random generator (burn
/// initialises the parameters a load then overwrites), and a new U-Net's layers are
/// initialised from that generator. So [`EnergyNet::new`](crate::EnergyNet::new) makes the
/// file ready before it seeds the device and reads it after, the same on a first run as on
/// every later one.
pub(crate) fn ensure_lite0(dir: &Path, network: Network, device: &Device) -> Result<PathBuf> {
    Ok(lite0(dir, network, device)?.1)
}

/// Where [`lite0`] keeps the converted network in `dir`.
pub fn lite0_path(dir: &Path) -> PathBuf {
    dir.join(format!("{}.bpk", EFFICIENTNET_LITE0.name))
}

/// The converted network in the burnpack at `path`, refused unless it holds every tensor of
/// EfficientNet-Lite0 and nothing else.
pub(crate) fn read_lite0(path: &Path, device: &Device) -> Result<EfficientNetLite0> {
    let mut net = EfficientNetLite0::new(3, true, device);
    let mut store = BurnpackStore::from_file(path)
        .auto_extension(false)
        .allow_partial(false)
        .validate(true);
    let applied = net
        .load_from(&mut store)
        .map_err(|e| ModelError::Pretrained(format!("{}: {e}", path.display())))?;
    if !applied.missing.is_empty() || !applied.errors.is_empty() || !applied.unused.is_empty() {
        return Err(ModelError::Pretrained(format!(
            "{} does not hold EfficientNet-Lite0 ({} missing, {} unused, {} mismatched tensors)",
            path.display(),
            applied.missing.len(),
            applied.unused.len(),
            applied.errors.len()
        )));
    }
    Ok(net)
}

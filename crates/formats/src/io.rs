//! File formats every crate shares: atomic writes, PNG images, and the `.npy` codec that
//! `energymap_geo::map_file` reads and writes energy maps with.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use energymap_grid::Grid;

/// Writes `path` through a temporary file in the same folder, synced to disk, and renames it
/// into place, so an interrupted run or a power cut never leaves a half-written (or empty)
/// file under the final name. Creates missing parent folders.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<()>,
) -> Result<()> {
    let mut set = OutputSet::new();
    set.add(path, write)?;
    set.commit()
}

/// Several output files written as one: each goes to a temporary file beside its final
/// path, and only when every one of them is complete and synced are they renamed into place.
/// A failure before [`commit`](Self::commit) (or dropping the set) removes the temporary
/// files and leaves every final path as it was.
#[derive(Default)]
pub struct OutputSet {
    pending: Vec<(PathBuf, tempfile::NamedTempFile)>,
}

impl OutputSet {
    /// An empty set: nothing staged, so committing it writes nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Checks, before any work, that files can be written under `paths`: none is a folder and
    /// no two name the same file. [`add`](Self::add) checks the same again.
    pub fn check(paths: &[&Path]) -> Result<()> {
        for (i, path) in paths.iter().enumerate() {
            if path.is_dir() {
                return Err(Error::Folder {
                    path: path.to_path_buf(),
                    message: "is a folder, so no file can be written under this name".into(),
                });
            }
            if paths[..i].iter().any(|p| same_path(p, path)) {
                return Err(Error::invalid(format!(
                    "{}: two outputs of one command would have this name",
                    path.display()
                )));
            }
        }
        Ok(())
    }

    /// Writes one member to its temporary file. Two members with the same path are an error
    /// (an `--out` whose picture would overwrite it, say).
    pub fn add(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<()>,
    ) -> Result<()> {
        self.add_with(path, write)
    }

    /// [`add`](Self::add) for a writer with an error type of its own (another crate's format).
    pub fn add_with<E: From<Error>>(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut BufWriter<&mut File>) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        let mut paths: Vec<&Path> = self.paths().collect();
        paths.push(path);
        Self::check(&paths)?;
        let dir = parent_dir(path);
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let mut builder = tempfile::Builder::new();
        builder.prefix(".energymap-").suffix(".tmp");
        // Temporary files are private (0600); outputs are ordinary files others may read.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o644));
        }
        let mut tmp = builder.tempfile_in(dir).map_err(|e| Error::io(dir, e))?;
        {
            let mut w = BufWriter::new(tmp.as_file_mut());
            write(&mut w)?;
            w.flush().map_err(|e| Error::io(path, e))?;
        }
        tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
        self.pending.push((path.to_path_buf(), tmp));
        Ok(())
    }

    /// Adds bytes.
    pub fn add_bytes(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.add(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
    }

    /// Adds text.
    pub fn add_text(&mut self, path: &Path, text: &str) -> Result<()> {
        self.add_bytes(path, text.as_bytes())
    }

    /// Adds an RGB image as PNG.
    pub fn add_png(&mut self, path: &Path, img: &image::RgbImage) -> Result<()> {
        self.add(path, |w| encode_png(w, path, img))
    }

    /// The final paths of the members so far.
    pub fn paths(&self) -> impl Iterator<Item = &Path> {
        self.pending.iter().map(|(p, _)| p.as_path())
    }

    /// Renames every member into place and syncs their folders.
    pub fn commit(self) -> Result<()> {
        let mut dirs: Vec<PathBuf> = Vec::new();
        for (path, tmp) in self.pending {
            tmp.persist(&path).map_err(|e| Error::io(&path, e.error))?;
            let dir = parent_dir(&path).to_path_buf();
            if !dirs.contains(&dir) {
                dirs.push(dir);
            }
        }
        // The renames themselves reach the disk only with their folder.
        #[cfg(unix)]
        for dir in dirs {
            File::open(&dir)
                .and_then(|d| d.sync_all())
                .map_err(|e| Error::io(&dir, e))?;
        }
        Ok(())
    }
}

/// Fills a new folder `out` through `write`, which writes into a temporary folder beside it;
/// the folder appears under its name only once complete. An existing non-empty `out` is an
/// error unless `replace`, and is then swapped out for the new one only at the end.
pub fn write_dir_atomic<T, E: From<Error>>(
    out: &Path,
    replace: bool,
    write: impl FnOnce(&Path) -> std::result::Result<T, E>,
) -> std::result::Result<T, E> {
    let occupied = match std::fs::read_dir(out) {
        Ok(mut entries) => entries.next().is_some(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err(Error::io(out, e).into()),
    };
    if occupied && !replace {
        return Err(Error::Folder {
            path: out.to_path_buf(),
            message: "exists and is not empty; choose another folder, or replace it".into(),
        }
        .into());
    }
    let parent = parent_dir(out);
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let tmp = tempfile::Builder::new()
        .prefix(".energymap-")
        .tempdir_in(parent)
        .map_err(|e| Error::io(parent, e))?;
    // Temporary folders are private (0700); the dataset is an ordinary folder.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755))
            .map_err(|e| Error::io(tmp.path(), e))?;
    }
    let value = write(tmp.path())?;
    let staged = tmp.keep();
    let old = if out.exists() {
        let aside = parent.join(format!(
            ".energymap-old-{}",
            staged
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        ));
        std::fs::rename(out, &aside).map_err(|e| Error::io(out, e))?;
        Some(aside)
    } else {
        None
    };
    if let Err(e) = std::fs::rename(&staged, out) {
        if let Some(aside) = &old {
            let _ = std::fs::rename(aside, out);
        }
        let _ = std::fs::remove_dir_all(&staged);
        return Err(Error::io(out, e).into());
    }
    if let Some(aside) = old {
        std::fs::remove_dir_all(&aside).map_err(|e| Error::io(&aside, e))?;
    }
    Ok(value)
}

/// Writes bytes atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Writes text atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_bytes(path, text.as_bytes())
}

/// Saves an RGB image as PNG, atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<()> {
    write_atomic(path, |w| encode_png(w, path, img))
}

/// Reads any RGB image the `image` crate decodes (PNG, JPEG, TIFF; palette PNGs expanded).
pub fn read_rgb(path: &Path) -> Result<image::RgbImage> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    let img = reader.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(img.to_rgb8())
}

/// The lower-cased extension of a path ("" when it has none).
pub fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

/// Reads a 2-D float32 or float64 `.npy` array (rows = y) as a map.
pub fn read_npy(path: &Path) -> Result<Grid<f32>> {
    let npy_err = |message: String| Error::Npy {
        path: path.to_path_buf(),
        message: energymap_data::one_line(&message),
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    // npyz multiplies the header's dimensions unchecked: vet them before it sees the file.
    let declared = npy_header_shape(&bytes).map_err(|m| npy_err(format!("not a .npy map: {m}")))?;
    let elements = declared
        .iter()
        .try_fold(1u64, |n, &d| n.checked_mul(d))
        .filter(|&n| n.saturating_mul(4) <= bytes.len() as u64);
    if elements.is_none() {
        return Err(npy_err(format!(
            "shape {declared:?} needs more data than the file's {} bytes",
            bytes.len()
        )));
    }
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| npy_err(format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 {
        return Err(npy_err(format!(
            "expected a 2-D array, found shape {shape:?}"
        )));
    }
    if npy.order() != npyz::Order::C {
        return Err(npy_err("expected C (row-major) order".into()));
    }
    // The header is the file's word only: a shape whose pixel count overflows, or exceeds
    // what the file holds, is refused before anything is allocated.
    let (h, w) = match (usize::try_from(shape[0]), usize::try_from(shape[1])) {
        (Ok(h), Ok(w)) => (h, w),
        _ => return Err(npy_err(format!("shape {shape:?} is too large"))),
    };
    let item = match npy.dtype() {
        npyz::DType::Plain(t) if t.to_string().ends_with("f4") => 4,
        npyz::DType::Plain(t) if t.to_string().ends_with("f8") => 8,
        other => {
            return Err(npy_err(format!(
                "expected float32 or float64, found {other:?}"
            )));
        }
    };
    let fits = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(item))
        .is_some_and(|bytes_needed| bytes_needed <= bytes.len());
    if !fits {
        return Err(npy_err(format!(
            "shape {shape:?} needs more data than the file's {} bytes",
            bytes.len()
        )));
    }
    let data: Vec<f32> = match npy.dtype() {
        npyz::DType::Plain(t) if t.to_string().ends_with("f4") => {
            npy.into_vec::<f32>().map_err(|e| npy_err(e.to_string()))?
        }
        npyz::DType::Plain(t) if t.to_string().ends_with("f8") => npy
            .into_vec::<f64>()
            .map_err(|e| npy_err(e.to_string()))?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        other => {
            return Err(npy_err(format!(
                "expected float32 or float64, found {other:?}"
            )));
        }
    };
    Grid::from_vec(w, h, data).ok_or_else(|| npy_err("data does not match its shape".into()))
}

/// The shape a `.npy` header declares, read by hand; a structured dtype (whose fields may carry
/// shapes of their own) is refused here too.
fn npy_header_shape(bytes: &[u8]) -> std::result::Result<Vec<u64>, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("no .npy magic string".into());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            let b = bytes.get(8..12).ok_or("header cut short")?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
        v => return Err(format!("unknown .npy version {v}")),
    };
    let header = start
        .checked_add(len)
        .and_then(|end| bytes.get(start..end))
        .ok_or("header cut short")?;
    let text = std::str::from_utf8(header).map_err(|_| "header is not text".to_string())?;
    let value_of = |key: &str| {
        text.find(&format!("'{key}'"))
            .map(|at| text[at + key.len() + 2..].trim_start_matches([' ', ':']))
    };
    if value_of("descr").is_some_and(|v| v.starts_with('[')) {
        return Err("a structured dtype is not an energy map".into());
    }
    let rest = value_of("shape").ok_or("the header declares no shape")?;
    let inner = rest
        .strip_prefix('(')
        .and_then(|r| r.split_once(')'))
        .map(|(inner, _)| inner)
        .ok_or("the header's shape is not a tuple")?;
    inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.trim_end_matches('L')
                .parse::<u64>()
                .map_err(|_| format!("shape entry '{d}' is not a size"))
        })
        .collect()
}

/// Writes a map as a 2-D float32 `.npy` array, atomically.
pub fn write_npy(path: &Path, map: &Grid<f32>) -> Result<()> {
    write_atomic(path, |w| encode_npy(w, path, map))
}

/// Encodes a PNG into `w` (`path` names it in errors).
pub fn encode_png(w: &mut impl std::io::Write, path: &Path, img: &image::RgbImage) -> Result<()> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|source| Error::Image {
            path: path.to_path_buf(),
            source,
        })?;
    w.write_all(bytes.get_ref()).map_err(|e| Error::io(path, e))
}

/// Encodes a 2-D float32 `.npy` array into `w`.
/// Encodes a map as a 2-D float32 `.npy` array into `w` (`path` names it in errors).
pub fn encode_npy(w: &mut impl std::io::Write, path: &Path, map: &Grid<f32>) -> Result<()> {
    use npyz::WriterBuilder;
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&[map.height() as u64, map.width() as u64])
        .writer(w)
        .begin_nd()
        .map_err(|e| Error::io(path, e))?;
    writer
        .extend(map.as_slice().iter().copied())
        .map_err(|e| Error::io(path, e))?;
    writer.finish().map_err(|e| Error::io(path, e))
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Whether two paths name one file (compared as written, and by their canonical folders).
fn same_path(a: &Path, b: &Path) -> bool {
    if a == b {
        return true;
    }
    let canonical = |p: &Path| {
        std::fs::canonicalize(parent_dir(p))
            .ok()
            .zip(p.file_name().map(|n| n.to_os_string()))
    };
    matches!((canonical(a), canonical(b)), (Some(x), Some(y)) if x == y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_is_written_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.csv"), dir.path().join("a.png"));
        write_text(&a, "old").unwrap();
        let mut set = OutputSet::new();
        set.add_text(&a, "new").unwrap();
        assert!(set.add(&b, |_| Err(Error::invalid("boom"))).is_err());
        drop(set);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        assert!(!b.exists());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary left"
        );

        let mut set = OutputSet::new();
        set.add_text(&a, "new").unwrap();
        let e = set.add_text(&dir.path().join("./a.csv"), "x").unwrap_err();
        assert!(e.to_string().contains("two outputs"), "{e}");
        std::fs::create_dir(&b).unwrap();
        let e = set.add_text(&b, "x").unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
        set.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new");
    }

    #[test]
    fn a_folder_appears_whole_and_replaces_only_when_asked() {
        let root = tempfile::tempdir().unwrap();
        let out = root.path().join("ds");
        write_dir_atomic(&out, false, |d| write_text(&d.join("one.txt"), "1")).unwrap();
        assert!(out.join("one.txt").is_file());
        let e = write_dir_atomic(&out, false, |_| Ok::<(), Error>(())).unwrap_err();
        assert!(e.to_string().contains("not empty"), "{e}");
        // A failed replacement leaves the old folder as it was.
        let r = write_dir_atomic(&out, true, |d| {
            write_text(&d.join("two.txt"), "2")?;
            Err::<(), _>(Error::invalid("boom"))
        });
        assert!(r.is_err());
        assert!(out.join("one.txt").is_file() && !out.join("two.txt").exists());
        write_dir_atomic(&out, true, |d| write_text(&d.join("two.txt"), "2")).unwrap();
        assert!(out.join("two.txt").is_file() && !out.join("one.txt").exists());
        let names: Vec<_> = std::fs::read_dir(root.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "no staging folder left: {names:?}");
    }

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_text(&p, "old").unwrap();
        let r = write_atomic(&p, |_| Err(Error::invalid("boom")));
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    }
}

//! Labelled dataset folders: `images/*.{png,jpg,jpeg,tif,tiff}`, `masks/<stem>.png` (RGB or
//! palette colour masks) and `classes.toml`; cut into fixed-size crops or overlapping tiles.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::read_rgb;
use energymap_data::classes::{ClassTable, LabelMap};

const IMAGE_EXTENSIONS: [&str; 5] = ["png", "jpg", "jpeg", "tif", "tiff"];

/// A labelled folder, opened and indexed; images are decoded on demand.
#[derive(Debug, Clone)]
pub struct LabelledFolder {
    root: PathBuf,
    classes: ClassTable,
    entries: Vec<Entry>,
}

/// One image/mask pair of a folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// The image's file name without its extension, which the mask shares.
    pub stem: String,
    /// The image, under `images/`.
    pub image: PathBuf,
    /// Its colour mask, `masks/<stem>.png`.
    pub mask: PathBuf,
}

/// A decoded image with its per-pixel labels.
#[derive(Debug, Clone)]
pub struct LabelledImage {
    /// The entry's stem; a crop appends `_x<x>_y<y>`, its top-left corner in pixels.
    pub stem: String,
    /// The image's pixels.
    pub rgb: image::RgbImage,
    /// The class of each pixel, as an index into the folder's class table; same size as `rgb`.
    pub labels: LabelMap,
}

/// A window into an image: top-left corner and size, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window {
    /// Left edge: pixels from the image's left.
    pub x: usize,
    /// Top edge: pixels from the image's top.
    pub y: usize,
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
}

impl LabelledFolder {
    /// Indexes a folder; every image needs a mask of the same stem, and `classes.toml` must parse.
    pub fn open(root: &Path) -> Result<Self> {
        let classes = ClassTable::from_toml_file(&root.join("classes.toml"))?;
        let images_dir = root.join("images");
        let read = std::fs::read_dir(&images_dir).map_err(|e| Error::io(&images_dir, e))?;
        let mut entries = Vec::new();
        for item in read {
            let item = item.map_err(|e| Error::io(&images_dir, e))?;
            let path = item.path();
            let ext = crate::io::extension(&path);
            if !IMAGE_EXTENSIONS.contains(&ext.as_str()) {
                continue;
            }
            let Some(stem) = path.file_stem().and_then(|s| s.to_str()).map(String::from) else {
                continue;
            };
            let mask = root.join("masks").join(format!("{stem}.png"));
            if !mask.is_file() {
                return Err(Error::MissingMask { image: path });
            }
            entries.push(Entry {
                stem,
                image: path,
                mask,
            });
        }
        if entries.is_empty() {
            return Err(Error::Folder {
                path: images_dir,
                message: "no images (png, jpg, jpeg, tif, tiff)".into(),
            });
        }
        entries.sort_by(|a, b| a.stem.cmp(&b.stem));
        Ok(Self {
            root: root.to_path_buf(),
            classes,
            entries,
        })
    }

    /// The folder as opened: the one holding `classes.toml`, `images/` and `masks/`.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The classes of its `classes.toml`, which the masks' colours map to.
    pub fn classes(&self) -> &ClassTable {
        &self.classes
    }

    /// Its image/mask pairs, sorted by stem; an index into these is what [`Self::load`] takes.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether it has no images: never, once opened, since [`Self::open`] refuses an empty
    /// folder.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Decodes entry `i`: its image and its mask mapped to class indices.
    pub fn load(&self, i: usize) -> Result<LabelledImage> {
        let entry = self.entries.get(i).ok_or_else(|| {
            Error::invalid(format!(
                "image index {i} out of range (folder has {})",
                self.len()
            ))
        })?;
        let rgb = read_rgb(&entry.image)?;
        let mask = read_rgb(&entry.mask)?;
        if mask.dimensions() != rgb.dimensions() {
            return Err(energymap_data::Error::SizeMismatch {
                what: format!("{} vs {}", entry.mask.display(), entry.image.display()),
                expected: (rgb.width() as usize, rgb.height() as usize),
                found: (mask.width() as usize, mask.height() as usize),
            }
            .into());
        }
        let labels = self.classes.labels_from_mask(&mask, &entry.mask)?;
        Ok(LabelledImage {
            stem: entry.stem.clone(),
            rgb,
            labels,
        })
    }
}

impl Entry {
    /// The tile (or flight, or area) the image was cut from: its stem up to the first `_`
    /// (`tile5_part003` is in `tile5`). Real imagery is split by group, so that no area lies
    /// on both sides of a train/test split.
    pub fn group(&self) -> &str {
        self.stem.split('_').next().unwrap_or(&self.stem)
    }
}

impl LabelledFolder {
    /// The indices of the images whose group is one of `groups`, in folder order.
    pub fn indices_in(&self, groups: &[&str]) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| groups.contains(&self.entries[i].group()))
            .collect()
    }

    /// The groups of the folder, sorted, each once.
    pub fn groups(&self) -> Vec<&str> {
        let mut g: Vec<&str> = self.entries.iter().map(Entry::group).collect();
        g.sort_unstable();
        g.dedup();
        g
    }

    /// Image `i` whole, as a scene to measure (training draws random crops of it).
    pub fn scene(&self, i: usize) -> Result<energymap_data::scene::Scene> {
        Ok(self.load(i)?.into_scene(self.classes.clone()))
    }

    /// Windows of `size` x `size` over image `i` overlapping by `overlap`, at most `most`
    /// of them spread evenly over the image, as scenes to measure: the test crops of a
    /// held-out image.
    pub fn tiled_scenes(
        &self,
        i: usize,
        size: usize,
        overlap: usize,
        most: usize,
    ) -> Result<Vec<energymap_data::scene::Scene>> {
        let img = self.load(i)?;
        let windows = tiles(
            img.labels.width(),
            img.labels.height(),
            size,
            overlap,
            &self.entries[i].image,
        )?;
        Ok(spread(&windows, most)
            .into_iter()
            .filter_map(|w| img.crop(w))
            .map(|c| c.into_scene(self.classes.clone()))
            .collect())
    }

    /// The `size` x `size` crops of images `range` (all when `None`) as scenes to measure; an
    /// image smaller than a crop is an error naming it.
    pub fn scenes(
        &self,
        range: Option<std::ops::Range<usize>>,
        size: usize,
    ) -> Result<Vec<energymap_data::scene::Scene>> {
        self.scenes_scaled(range, size, &[])
    }

    /// [`Self::scenes`] with image `i` first resampled by `factors[i]` (1 where the slice
    /// ends): a folder of imagery at several known ground sample distances put at one, each
    /// factor being the image's GSD over the wanted one. A factor that leaves no pixel, or an
    /// image then smaller than a crop, is an error naming the image.
    pub fn scenes_scaled(
        &self,
        range: Option<std::ops::Range<usize>>,
        size: usize,
        factors: &[f64],
    ) -> Result<Vec<energymap_data::scene::Scene>> {
        let mut scenes = Vec::new();
        for i in range.unwrap_or(0..self.len()) {
            let path = &self.entries[i].image;
            let mut scene = self.load(i)?.into_scene(self.classes.clone());
            let factor = factors.get(i).copied().unwrap_or(1.0);
            if factor != 1.0 {
                scene = scene.rescaled(factor).ok_or_else(|| Error::BadScale {
                    path: path.clone(),
                    factor,
                })?;
            }
            let (w, h) = (scene.labels.width(), scene.labels.height());
            let windows = crops(w, h, size);
            if windows.is_empty() {
                return Err(Error::ImageTooSmall {
                    path: path.clone(),
                    found: (w, h),
                    tile: size,
                });
            }
            scenes.extend(
                windows
                    .into_iter()
                    .filter_map(|win| scene.crop(win.x, win.y, win.width, win.height)),
            );
        }
        Ok(scenes)
    }
}

impl LabelledImage {
    /// This image as a scene to measure, with its folder's classes.
    pub fn into_scene(self, classes: ClassTable) -> energymap_data::Scene {
        energymap_data::Scene::from_labelled(self.rgb, self.labels, classes)
    }

    /// The window's image and labels.
    pub fn crop(&self, w: Window) -> Option<LabelledImage> {
        if w.x + w.width > self.labels.width() || w.y + w.height > self.labels.height() {
            return None;
        }
        let rgb = image::imageops::crop_imm(
            &self.rgb,
            w.x as u32,
            w.y as u32,
            w.width as u32,
            w.height as u32,
        )
        .to_image();
        Some(LabelledImage {
            stem: format!("{}_x{}_y{}", self.stem, w.x, w.y),
            rgb,
            labels: self.labels.crop(w.x, w.y, w.width, w.height)?,
        })
    }
}

/// Windows of `tile` x `tile` covering a `width` x `height` image with at least `overlap`
/// pixels shared between neighbours; the last row and column are flush with the edges. An
/// image smaller than a tile is an error naming it.
pub fn tiles(
    width: usize,
    height: usize,
    tile: usize,
    overlap: usize,
    path: &Path,
) -> Result<Vec<Window>> {
    if tile == 0 || overlap >= tile {
        return Err(Error::invalid(format!(
            "tile size {tile} must be positive and larger than the overlap {overlap}"
        )));
    }
    if width < tile || height < tile {
        return Err(Error::ImageTooSmall {
            path: path.to_path_buf(),
            found: (width, height),
            tile,
        });
    }
    let starts = |len: usize| -> Vec<usize> {
        let stride = tile - overlap;
        let n = (len - tile).div_ceil(stride) + 1;
        if n == 1 {
            return vec![0];
        }
        // Spread the starts evenly so every overlap is at least the one asked for.
        (0..n).map(|i| i * (len - tile) / (n - 1)).collect()
    };
    let (xs, ys) = (starts(width), starts(height));
    Ok(ys
        .iter()
        .flat_map(|&y| {
            xs.iter().map(move |&x| Window {
                x,
                y,
                width: tile,
                height: tile,
            })
        })
        .collect())
}

/// At most `most` of a grid of windows (as [`tiles`] gives them), an evenly spaced sub-grid
/// that keeps the first and last row and column, so the whole image is still sampled.
pub fn spread(windows: &[Window], most: usize) -> Vec<Window> {
    if windows.len() <= most {
        return windows.to_vec();
    }
    let axis = |f: fn(&Window) -> usize| {
        let mut v: Vec<usize> = windows.iter().map(f).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let (xs, ys) = (axis(|w| w.x), axis(|w| w.y));
    // Grow the sub-grid one row or column at a time, the axis sampled more sparsely first,
    // while it fits in `most`.
    let (nx, ny) = (xs.len(), ys.len());
    let (mut kx, mut ky) = (1, 1);
    loop {
        let grow_x = kx < nx && (kx + 1) * ky <= most;
        let grow_y = ky < ny && kx * (ky + 1) <= most;
        match (grow_x, grow_y) {
            (true, true) if kx * ny <= ky * nx => kx += 1,
            (true, true) => ky += 1,
            (true, false) => kx += 1,
            (false, true) => ky += 1,
            (false, false) => break,
        }
    }
    let pick = |v: &[usize], k: usize| -> Vec<usize> {
        (0..k)
            .map(|j| {
                v[if k == 1 {
                    0
                } else {
                    j * (v.len() - 1) / (k - 1)
                }]
            })
            .collect()
    };
    let (xs, ys) = (pick(&xs, kx), pick(&ys, ky));
    windows
        .iter()
        .filter(|w| xs.contains(&w.x) && ys.contains(&w.y))
        .copied()
        .collect()
}

/// Non-overlapping `tile` x `tile` crops, as many as fit, centred in the image.
pub fn crops(width: usize, height: usize, tile: usize) -> Vec<Window> {
    if tile == 0 {
        return Vec::new();
    }
    let (nx, ny) = (width / tile, height / tile);
    let (ox, oy) = ((width - nx * tile) / 2, (height - ny * tile) / 2);
    (0..ny)
        .flat_map(|j| {
            (0..nx).map(move |i| Window {
                x: ox + i * tile,
                y: oy + j * tile,
                width: tile,
                height: tile,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_with_overlap_and_touch_edges() {
        let t = tiles(600, 256, 256, 32, Path::new("x")).unwrap();
        let xs: Vec<usize> = t.iter().map(|w| w.x).collect();
        assert_eq!(xs, vec![0, 172, 344]);
        assert!(t.iter().all(|w| w.y == 0));
        for pair in xs.windows(2) {
            assert!(pair[0] + 256 - pair[1] >= 32);
        }
        assert!(
            tiles(100, 300, 256, 0, Path::new("small.png"))
                .unwrap_err()
                .to_string()
                .contains("small.png")
        );
    }

    #[test]
    fn group_is_the_stem_up_to_the_first_underscore() {
        let entry = |stem: &str| Entry {
            stem: stem.into(),
            image: PathBuf::new(),
            mask: PathBuf::new(),
        };
        assert_eq!(entry("tile5_part003").group(), "tile5");
        assert_eq!(entry("a_b_c").group(), "a");
        assert_eq!(entry("plain").group(), "plain");
    }

    #[test]
    fn spread_keeps_a_sub_grid_with_the_edges() {
        let t = tiles(1126, 1058, 256, 128, Path::new("x")).unwrap();
        assert_eq!(t.len(), 64);
        let s = spread(&t, 16);
        assert_eq!(s.len(), 16);
        assert!(s.iter().any(|w| w.x == 0) && s.iter().any(|w| w.x + 256 == 1126));
        assert!(s.iter().any(|w| w.y == 0) && s.iter().any(|w| w.y + 256 == 1058));
        assert_eq!(spread(&t, 1000), t);
        assert_eq!(spread(&t, 1).len(), 1);
        assert_eq!(spread(&t, 12).len(), 12);
    }

    #[test]
    fn crops_fit_inside() {
        let c = crops(600, 520, 256);
        assert_eq!(c.len(), 4);
        assert!(c.iter().all(|w| w.x + 256 <= 600 && w.y + 256 <= 520));
    }
}

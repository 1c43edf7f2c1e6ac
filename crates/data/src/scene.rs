//! Scenes: an aerial image with a terrain label per pixel and its class table, generated
//! (`energymap-synthetic`) or a labelled image of a real site; and the generated families, the
//! reference's two sites: a cornfield (Rover) and a garden (Husky).

use serde::{Deserialize, Serialize};

use crate::classes::{ClassInfo, ClassTable, LabelMap};

/// The scene families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Environment {
    /// Dirt roads, grass verges and patches, fields of corn rows (untraversable).
    Cornfield,
    /// A neighbouring cornfield: same classes, other season, soil, row spacing and roads
    /// (the reference's "similar area" test set).
    SimilarCornfield,
    /// Lawn, concrete paths and patios, a dirt road, shrubs and buildings (untraversable).
    Garden,
}

impl Environment {
    /// Every family, in declaration order.
    pub const ALL: [Environment; 3] = [Self::Cornfield, Self::SimilarCornfield, Self::Garden];

    /// The kebab-case name used on the command line and in files, as `from_str` parses it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Cornfield => "cornfield",
            Self::SimilarCornfield => "similar-cornfield",
            Self::Garden => "garden",
        }
    }

    /// The classes of this environment, with the built-in robots' costs as cost keys (from
    /// [`crate::robot::REFERENCE_COSTS`], untraversable classes at the fixed cost).
    pub fn class_table(&self) -> ClassTable {
        use crate::robot::{BUILTIN_ROBOTS, DEFAULT_UNTRAVERSABLE_COST, reference_cost};
        let class = |name: &str, rgb, traversable| {
            let mut c = ClassInfo::new(name, rgb, traversable);
            for robot in BUILTIN_ROBOTS {
                let cost = if traversable {
                    reference_cost(robot, name)
                } else {
                    Some(DEFAULT_UNTRAVERSABLE_COST)
                };
                if let Some(e) = cost {
                    c.costs.insert(robot.to_string(), e);
                }
            }
            c
        };
        // Shared classes keep one colour across environments.
        let dirt = class("dirt", [166, 124, 82], true);
        let grass = class("grass", [80, 200, 80], true);
        let blocked = |name: &str, rgb| class(name, rgb, false);
        let classes = match self {
            Self::Cornfield | Self::SimilarCornfield => {
                vec![dirt, grass, blocked("corn", [255, 220, 0])]
            }
            Self::Garden => vec![
                class("concrete", [180, 180, 180], true),
                dirt,
                grass,
                blocked("shrub", [0, 100, 0]),
                blocked("building", [200, 40, 40]),
            ],
        };
        ClassTable::new(classes).expect("built-in class tables are valid")
    }
}

impl std::str::FromStr for Environment {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|e| e.name() == s)
            .ok_or_else(|| {
                format!("unknown environment '{s}' (cornfield, similar-cornfield, garden)")
            })
    }
}

/// One scene: generated, or a labelled image of a real site.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The generator's family; `None` for a real labelled image.
    pub environment: Option<Environment>,
    /// The aerial image, the same size as `labels`.
    pub rgb: image::RgbImage,
    /// Class index per pixel, into `classes`.
    pub labels: LabelMap,
    /// The classes the labels index: names, colours, traversability and costs.
    pub classes: ClassTable,
}

impl Scene {
    /// A real labelled image (a crop of a labelled folder, say) as a scene to measure.
    pub fn from_labelled(rgb: image::RgbImage, labels: LabelMap, classes: ClassTable) -> Self {
        Self {
            environment: None,
            rgb,
            labels,
            classes,
        }
    }

    /// The `w` x `h` window at (`x0`, `y0`); `None` when it leaves the scene. Training draws
    /// random crops of larger labelled scenes this way, so a few images give many examples.
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Option<Scene> {
        let labels = self.labels.crop(x0, y0, w, h)?;
        let rgb = image::imageops::crop_imm(&self.rgb, x0 as u32, y0 as u32, w as u32, h as u32)
            .to_image();
        Some(Scene {
            environment: self.environment,
            rgb,
            labels,
            classes: self.classes.clone(),
        })
    }

    /// The scene resampled to `w` x `h`: RGB by a triangle filter, labels by nearest
    /// neighbour (a class is never blended into another). `None` for an empty size. How a
    /// training crop changes its ground sample distance, and how a test image is put at
    /// another scale.
    pub fn resized(&self, w: usize, h: usize) -> Option<Scene> {
        use image::imageops::{FilterType, resize};
        if w == 0 || h == 0 {
            return None;
        }
        let (w0, h0) = (self.labels.width() as u32, self.labels.height() as u32);
        let labels = image::GrayImage::from_raw(w0, h0, self.labels.as_slice().to_vec())?;
        let labels = resize(&labels, w as u32, h as u32, FilterType::Nearest);
        Some(Scene {
            environment: self.environment,
            rgb: resize(&self.rgb, w as u32, h as u32, FilterType::Triangle),
            labels: energymap_grid::Grid::from_vec(w, h, labels.into_raw())?,
            classes: self.classes.clone(),
        })
    }

    /// The scene at `factor` times its pixel size (2: each ground metre covers twice the
    /// pixels), its sides rounded; `None` when that leaves no pixel or the factor is not a
    /// positive number.
    pub fn rescaled(&self, factor: f64) -> Option<Scene> {
        if !(factor.is_finite() && factor > 0.0) {
            return None;
        }
        let side = |n: usize| (n as f64 * factor).round() as usize;
        self.resized(side(self.labels.width()), side(self.labels.height()))
    }
}

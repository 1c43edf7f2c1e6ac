//! Terrain classes: names, mask colours, traversability and per-robot costs (`classes.toml`).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use energymap_grid::Grid;

/// Per-pixel class indices into a [`ClassTable`].
pub type LabelMap = Grid<u8>;

/// One terrain class.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassInfo {
    /// Unique within a table; how robot profiles' `[costs]` refer to the class (e.g. "dirt").
    pub name: String,
    /// Colour of the class in RGB masks.
    pub rgb: [u8; 3],
    /// Whether a ground robot can drive on it (and so measure it).
    pub traversable: bool,
    /// Excluded from losses and metrics (e.g. unannotated borders).
    pub ignore: bool,
    /// Unit-distance energy (J/m) per robot name, from the table's extra numeric keys.
    pub costs: BTreeMap<String, f32>,
}

impl ClassInfo {
    /// A class with no robot costs.
    pub fn new(name: &str, rgb: [u8; 3], traversable: bool) -> Self {
        Self {
            name: name.to_string(),
            rgb,
            traversable,
            ignore: false,
            costs: BTreeMap::new(),
        }
    }

    /// Whether a robot can drive here and the pixel counts in metrics.
    pub fn measurable(&self) -> bool {
        self.traversable && !self.ignore
    }
}

/// The classes of one dataset, indexed by the values of a [`LabelMap`] (at most 256).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassTable {
    classes: Vec<ClassInfo>,
}

impl ClassTable {
    /// Builds a table; names and colours must be unique, at most 256 classes.
    pub fn new(classes: Vec<ClassInfo>) -> Result<Self> {
        if classes.is_empty() || classes.len() > 256 {
            return Err(Error::invalid(format!(
                "a class table needs 1 to 256 classes, got {}",
                classes.len()
            )));
        }
        for (i, a) in classes.iter().enumerate() {
            for b in &classes[i + 1..] {
                if a.name == b.name {
                    return Err(Error::invalid(format!(
                        "class name '{}' is listed twice",
                        a.name
                    )));
                }
                if a.rgb == b.rgb {
                    return Err(Error::invalid(format!(
                        "classes '{}' and '{}' share the mask colour {:?}",
                        a.name, b.name, a.rgb
                    )));
                }
            }
        }
        Ok(Self { classes })
    }

    /// Reads a `classes.toml`: `[[class]]` tables with `name`, `rgb`, `traversable`, optional
    /// `ignore`, and one numeric cost key per robot.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text).map_err(|e| match e {
            Error::Invalid { message } => Error::Classes {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// Parses the text of a `classes.toml`.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| Error::invalid(toml_message(text, &e)))?;
        if let Some(key) = table.keys().find(|k| k.as_str() != "class") {
            return Err(Error::invalid(format!(
                "unknown top-level key '{key}' (only [[class]] tables belong here)"
            )));
        }
        let entries = table
            .get("class")
            .and_then(|v| v.as_array())
            .ok_or_else(|| Error::invalid("no [[class]] entries"))?;
        let mut classes = Vec::with_capacity(entries.len());
        for (i, entry) in entries.iter().enumerate() {
            classes.push(parse_class(i, entry)?);
        }
        Self::new(classes)
    }

    /// The table as `classes.toml` text, readable by [`ClassTable::from_toml_str`].
    pub fn to_toml_string(&self) -> String {
        let mut out = String::from(
            "# Terrain classes: mask colour, traversability, unit-distance energy (J/m) per robot.\n",
        );
        for c in &self.classes {
            out.push_str("\n[[class]]\n");
            out.push_str(&format!("name = {:?}\n", c.name));
            out.push_str(&format!(
                "rgb = [{}, {}, {}]\n",
                c.rgb[0], c.rgb[1], c.rgb[2]
            ));
            out.push_str(&format!("traversable = {}\n", c.traversable));
            if c.ignore {
                out.push_str("ignore = true\n");
            }
            for (robot, cost) in &c.costs {
                out.push_str(&format!("{robot} = {cost:?}\n"));
            }
        }
        out
    }

    /// Number of classes, 1 to 256.
    pub fn len(&self) -> usize {
        self.classes.len()
    }

    /// Whether it has no class; never for a table from [`ClassTable::new`], which needs one.
    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    /// The class with label `index`; `None` past the end of the table.
    pub fn get(&self, index: u8) -> Option<&ClassInfo> {
        self.classes.get(index as usize)
    }

    /// The classes in label order: the n-th is label n.
    pub fn iter(&self) -> impl Iterator<Item = &ClassInfo> {
        self.classes.iter()
    }

    /// Index of the class called `name`.
    pub fn index_of(&self, name: &str) -> Option<u8> {
        self.classes
            .iter()
            .position(|c| c.name == name)
            .map(|i| i as u8)
    }

    /// Index of the class with mask colour `rgb`.
    pub fn index_of_rgb(&self, rgb: [u8; 3]) -> Option<u8> {
        self.classes
            .iter()
            .position(|c| c.rgb == rgb)
            .map(|i| i as u8)
    }

    /// Robot names that have a cost key on at least one class.
    pub fn cost_keys(&self) -> Vec<String> {
        let mut keys: Vec<String> = self
            .classes
            .iter()
            .flat_map(|c| c.costs.keys().cloned())
            .collect();
        keys.sort();
        keys.dedup();
        keys
    }

    /// Per pixel: can the robot drive (and measure) here?
    pub fn measurable_mask(&self, labels: &LabelMap) -> Grid<bool> {
        let lut: Vec<bool> = (0..=255u8)
            .map(|i| self.get(i).is_some_and(ClassInfo::measurable))
            .collect();
        labels.map(|&l| lut[l as usize])
    }

    /// Per pixel: does it count in losses and metrics?
    pub fn evaluated_mask(&self, labels: &LabelMap) -> Grid<bool> {
        let lut: Vec<bool> = (0..=255u8)
            .map(|i| self.get(i).is_some_and(|c| !c.ignore))
            .collect();
        labels.map(|&l| lut[l as usize])
    }

    /// Colour mask of a label map, as written to `masks/`.
    pub fn colourise(&self, labels: &LabelMap) -> image::RgbImage {
        let lut: Vec<[u8; 3]> = (0..=255u8)
            .map(|i| self.get(i).map_or([0, 0, 0], |c| c.rgb))
            .collect();
        image::RgbImage::from_fn(labels.width() as u32, labels.height() as u32, |x, y| {
            image::Rgb(lut[*labels.get(x as usize, y as usize) as usize])
        })
    }

    /// Label map of a colour mask; an unlisted colour is an error naming the first such pixel.
    pub fn labels_from_mask(&self, mask: &image::RgbImage, path: &Path) -> Result<LabelMap> {
        let (w, h) = (mask.width() as usize, mask.height() as usize);
        let mut labels = Vec::with_capacity(w * h);
        // Masks use few colours: remember the last hit to skip the table search.
        let mut last: Option<([u8; 3], u8)> = None;
        for (x, y, p) in mask.enumerate_pixels() {
            let rgb = p.0;
            let class = match last {
                Some((c, i)) if c == rgb => i,
                _ => {
                    let i = self
                        .index_of_rgb(rgb)
                        .ok_or_else(|| Error::UnknownMaskColour {
                            path: path.to_path_buf(),
                            x: x as usize,
                            y: y as usize,
                            rgb,
                        })?;
                    last = Some((rgb, i));
                    i
                }
            };
            labels.push(class);
        }
        Ok(Grid::from_vec(w, h, labels).expect("one label per mask pixel"))
    }
}

/// A TOML error as one line: where it is (line and column) and what is wrong, without the
/// snippet of the file the `toml` crate draws below it.
pub(crate) fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let what = crate::error::one_line(e.message());
    match e.span().and_then(|span| text.get(..span.start)) {
        Some(before) => {
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line}, column {column}: {what}")
        }
        None => what,
    }
}

fn parse_class(i: usize, entry: &toml::Value) -> Result<ClassInfo> {
    let t = entry
        .as_table()
        .ok_or_else(|| Error::invalid(format!("class #{} is not a table", i + 1)))?;
    let name = t
        .get("name")
        .and_then(|v| v.as_str())
        .ok_or_else(|| Error::invalid(format!("class #{} has no string 'name'", i + 1)))?
        .to_string();
    let rgb = t
        .get("rgb")
        .and_then(|v| v.as_array())
        .filter(|a| a.len() == 3)
        .and_then(|a| {
            let c: Option<Vec<u8>> = a
                .iter()
                .map(|v| v.as_integer().and_then(|n| u8::try_from(n).ok()))
                .collect();
            c.map(|c| [c[0], c[1], c[2]])
        })
        .ok_or_else(|| {
            Error::invalid(format!(
                "class '{name}': 'rgb' must be three integers 0..=255"
            ))
        })?;
    let flag = |key: &str| -> Result<Option<bool>> {
        match t.get(key) {
            None => Ok(None),
            Some(v) => v.as_bool().map(Some).ok_or_else(|| {
                Error::invalid(format!("class '{name}': '{key}' must be true or false"))
            }),
        }
    };
    let ignore = flag("ignore")?.unwrap_or(false);
    let traversable = match flag("traversable")? {
        Some(v) => v,
        None if ignore => false,
        None => {
            return Err(Error::invalid(format!(
                "class '{name}': 'traversable' is required unless the class is ignored"
            )));
        }
    };
    let mut costs = BTreeMap::new();
    for (key, value) in t {
        if matches!(key.as_str(), "name" | "rgb" | "traversable" | "ignore") {
            continue;
        }
        let cost = value
            .as_float()
            .or_else(|| value.as_integer().map(|n| n as f64))
            .ok_or_else(|| {
                Error::invalid(format!(
                    "class '{name}': cost '{key}' must be a number (J/m)"
                ))
            })?;
        if !cost.is_finite() || cost < 0.0 {
            return Err(Error::invalid(format!(
                "class '{name}': cost '{key}' = {cost} must be finite and non-negative"
            )));
        }
        costs.insert(key.clone(), cost as f32);
    }
    Ok(ClassInfo {
        name,
        rgb,
        traversable,
        ignore,
        costs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = r#"
[[class]]
name = "dirt"
rgb = [150, 120, 90]
traversable = true
rover = 117.0
husky = 170

[[class]]
name = "wall"
rgb = [10, 10, 10]
traversable = false

[[class]]
name = "border"
rgb = [0, 0, 0]
ignore = true
"#;

    #[test]
    fn parses_costs_flags_and_round_trips() {
        let t = ClassTable::from_toml_str(SAMPLE).unwrap();
        assert_eq!(t.len(), 3);
        let dirt = t.get(0).unwrap();
        assert_eq!(dirt.costs["rover"], 117.0);
        assert_eq!(dirt.costs["husky"], 170.0);
        assert!(t.get(2).unwrap().ignore && !t.get(2).unwrap().traversable);
        assert_eq!(t.cost_keys(), vec!["husky", "rover"]);
        let again = ClassTable::from_toml_str(&t.to_toml_string()).unwrap();
        assert_eq!(again, t);
    }

    #[test]
    fn rejects_bad_tables_with_the_reason() {
        let bad_rgb = "[[class]]\nname='a'\nrgb=[1,2]\ntraversable=true\n";
        let e = ClassTable::from_toml_str(bad_rgb).unwrap_err().to_string();
        assert!(e.contains("rgb"), "{e}");
        let dup = "[[class]]\nname='a'\nrgb=[1,2,3]\ntraversable=true\n[[class]]\nname='b'\nrgb=[1,2,3]\ntraversable=true\n";
        let e = ClassTable::from_toml_str(dup).unwrap_err().to_string();
        assert!(e.contains("share the mask colour"), "{e}");
        let bad_cost = "[[class]]\nname='a'\nrgb=[1,2,3]\ntraversable=true\nrover='x'\n";
        assert!(
            ClassTable::from_toml_str(bad_cost)
                .unwrap_err()
                .to_string()
                .contains("rover")
        );
    }

    #[test]
    fn mask_round_trip_and_unknown_colour() {
        let t = ClassTable::from_toml_str(SAMPLE).unwrap();
        let labels = Grid::from_fn(5, 4, |x, y| ((x + y) % 3) as u8);
        let mask = t.colourise(&labels);
        assert_eq!(
            t.labels_from_mask(&mask, Path::new("m.png")).unwrap(),
            labels
        );
        let mut bad = mask.clone();
        bad.put_pixel(3, 2, image::Rgb([1, 2, 3]));
        let e = t
            .labels_from_mask(&bad, Path::new("m.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("(3, 2)") && e.contains("m.png"), "{e}");
    }
}

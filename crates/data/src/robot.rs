//! Robot profiles: the unit-distance energy a robot spends on each terrain class.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::classes::{ClassInfo, ClassTable, LabelMap};
use crate::error::{Error, Result};
use energymap_grid::Grid;

/// The reference's cost of terrain a robot cannot drive on (J/m).
pub const DEFAULT_UNTRAVERSABLE_COST: f32 = 250.0;

/// Measurement noise (J/m, one standard deviation per logged sample) when a profile gives none.
pub const DEFAULT_NOISE_STD: f32 = 5.0;

/// Built-in robot names.
pub const BUILTIN_ROBOTS: [&str; 2] = ["rover", "husky"];

/// The reference's measured unit-distance energies (robot, terrain class, J/m): the one source
/// the built-in robots and the generated environments' class tables take their costs from.
/// Untraversable classes (corn, shrub, building) cost [`DEFAULT_UNTRAVERSABLE_COST`] for
/// every robot and are not listed.
pub const REFERENCE_COSTS: [(&str, &str, f32); 5] = [
    ("rover", "dirt", 117.0),
    ("rover", "grass", 185.0),
    ("husky", "dirt", 170.0),
    ("husky", "concrete", 160.0),
    ("husky", "grass", 240.0),
];

/// The reference's cost for `robot` on traversable `class`, if it measured one.
pub fn reference_cost(robot: &str, class: &str) -> Option<f32> {
    REFERENCE_COSTS
        .iter()
        .find(|(r, c, _)| *r == robot && *c == class)
        .map(|&(_, _, e)| e)
}

/// What one robot spends per metre on each terrain class, and how noisy its logs are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// Names the robot in messages and outputs: a built-in's, a cost key, or the TOML's `name`.
    pub name: String,
    /// Unit-distance energy (J/m) by class name.
    pub costs: BTreeMap<String, f32>,
    /// Standard deviation of one logged sample's unit-distance energy (J/m).
    #[serde(default = "default_noise")]
    pub noise_std: f32,
    /// Cost assigned to untraversable pixels in ground-truth maps (J/m).
    #[serde(default = "default_untraversable")]
    pub untraversable_cost: f32,
}

fn default_noise() -> f32 {
    DEFAULT_NOISE_STD
}

fn default_untraversable() -> f32 {
    DEFAULT_UNTRAVERSABLE_COST
}

impl RobotProfile {
    /// The reference's robots ([`REFERENCE_COSTS`]): the small `rover` in a cornfield (dirt
    /// 117, grass 185; corn untraversable at 250) and the heavier `husky` in a garden (dirt
    /// 170, concrete 160, grass 240).
    ///
    /// ```
    /// use energymap_data::{Environment, RobotProfile};
    /// let husky = RobotProfile::builtin("husky").unwrap();
    /// assert_eq!(husky.costs["concrete"], 160.0);
    /// // Every class of the generated garden the Husky can drive on has its cost.
    /// let garden = Environment::Garden.class_table();
    /// assert!(garden.iter().filter(|c| c.traversable).all(|c| husky.costs.contains_key(&c.name)));
    /// ```
    pub fn builtin(name: &str) -> Option<Self> {
        let noise_std = match name {
            "rover" => 6.0,
            "husky" => 8.0,
            _ => return None,
        };
        let costs = REFERENCE_COSTS
            .iter()
            .filter(|(robot, _, _)| *robot == name)
            .map(|&(_, class, e)| (class.to_string(), e))
            .collect();
        Some(Self {
            name: name.to_string(),
            costs,
            noise_std,
            untraversable_cost: DEFAULT_UNTRAVERSABLE_COST,
        })
    }

    /// Reads a profile TOML: `name`, optional `noise_std` and `untraversable_cost`, and a
    /// `[costs]` table of class name to J/m.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let profile: Self = toml::from_str(&text).map_err(|e| Error::RobotToml {
            path: path.to_path_buf(),
            message: crate::classes::toml_message(&text, &e),
        })?;
        profile.validate().map_err(|e| Error::RobotToml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(profile)
    }

    /// The profile given by the cost key `key` of a class table. A key that names a built-in
    /// robot keeps that robot's noise; the untraversable cost is the highest such class cost.
    pub fn from_class_table(table: &ClassTable, key: &str) -> Option<Self> {
        let costs: BTreeMap<String, f32> = table
            .iter()
            .filter(|c| c.traversable && !c.ignore)
            .filter_map(|c| c.costs.get(key).map(|&v| (c.name.clone(), v)))
            .collect();
        if costs.is_empty() {
            return None;
        }
        let untraversable_cost = table
            .iter()
            .filter(|c| !c.traversable && !c.ignore)
            .filter_map(|c| c.costs.get(key).copied())
            .fold(None, |m: Option<f32>, v| Some(m.map_or(v, |m| m.max(v))))
            .unwrap_or(DEFAULT_UNTRAVERSABLE_COST);
        let noise_std = Self::builtin(key).map_or(DEFAULT_NOISE_STD, |b| b.noise_std);
        Some(Self {
            name: key.to_string(),
            costs,
            noise_std,
            untraversable_cost,
        })
    }

    /// Resolves a `--robot` argument: a cost key of the dataset's class table (the dataset's own
    /// mapping wins), a built-in name, or a profile TOML file.
    pub fn resolve(spec: &str, classes: Option<&ClassTable>) -> Result<Self> {
        if let Some(p) = classes.and_then(|t| Self::from_class_table(t, spec)) {
            return Ok(p);
        }
        if let Some(p) = Self::builtin(spec) {
            return Ok(p);
        }
        let path = Path::new(spec);
        if path.is_file() {
            return Self::from_toml_file(path);
        }
        Err(Error::UnknownRobot {
            name: spec.to_string(),
            builtins: BUILTIN_ROBOTS.join(", "),
        })
    }

    /// Checks every number is finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        let check = |what: String, v: f32| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::InvalidValue {
                    what,
                    value: v as f64,
                })
            }
        };
        for (class, &v) in &self.costs {
            check(format!("robot '{}' cost of '{class}'", self.name), v)?;
        }
        check(format!("robot '{}' noise_std", self.name), self.noise_std)?;
        check(
            format!("robot '{}' untraversable_cost", self.name),
            self.untraversable_cost,
        )
    }

    /// The same robot with every traversable cost and the noise multiplied by `k`; the
    /// untraversable cost is a convention, not a measurement, so it stays.
    pub fn scaled(&self, k: f32) -> Self {
        Self {
            name: format!("{}x{k}", self.name),
            costs: self
                .costs
                .iter()
                .map(|(c, &v)| (c.clone(), v * k))
                .collect(),
            noise_std: self.noise_std * k,
            untraversable_cost: self.untraversable_cost,
        }
    }

    /// Cost per class index: traversable classes their J/m, untraversable ones the fixed high
    /// cost, ignored ones NaN. A traversable class without a cost is an error.
    pub fn class_costs(&self, table: &ClassTable) -> Result<Vec<f32>> {
        table.iter().map(|c| self.class_cost(c)).collect()
    }

    /// The true per-pixel energy map (J/m) of a label map for this robot. Only the classes that
    /// occur need a cost.
    pub fn energy_map(&self, labels: &LabelMap, table: &ClassTable) -> Result<Grid<f32>> {
        let mut present = [false; 256];
        for &l in labels.as_slice() {
            present[l as usize] = true;
        }
        let mut lut = [f32::NAN; 256];
        for (i, c) in table.iter().enumerate() {
            if present[i] {
                lut[i] = self.class_cost(c)?;
            }
        }
        Ok(labels.map(|&l| lut[l as usize]))
    }

    fn class_cost(&self, c: &ClassInfo) -> Result<f32> {
        if c.ignore {
            Ok(f32::NAN)
        } else if !c.traversable {
            Ok(self.untraversable_cost)
        } else {
            self.traversable_cost(&c.name)
        }
    }

    /// The robot's cost (J/m) on a traversable class; an error naming both if it has none.
    pub fn traversable_cost(&self, class: &str) -> Result<f32> {
        self.costs
            .get(class)
            .copied()
            .ok_or_else(|| Error::MissingCost {
                robot: self.name.clone(),
                class: class.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_have_the_reference_costs() {
        let r = RobotProfile::builtin("rover").unwrap();
        assert_eq!((r.costs["dirt"], r.costs["grass"]), (117.0, 185.0));
        assert_eq!(r.untraversable_cost, 250.0);
        let h = RobotProfile::builtin("husky").unwrap();
        assert_eq!(
            (h.costs["dirt"], h.costs["concrete"], h.costs["grass"]),
            (170.0, 160.0, 240.0)
        );
        assert_eq!(h.untraversable_cost, 250.0);
        assert!(RobotProfile::builtin("wall-e").is_none());
    }

    #[test]
    fn the_generated_environments_agree_with_the_builtin_robots() {
        use crate::scene::Environment;
        for env in Environment::ALL {
            let table = env.class_table();
            for name in BUILTIN_ROBOTS {
                let robot = RobotProfile::builtin(name).unwrap();
                let from_table = RobotProfile::from_class_table(&table, name).unwrap();
                for (class, cost) in &from_table.costs {
                    assert_eq!(robot.costs.get(class), Some(cost), "{name} on {class}");
                }
                assert_eq!(from_table.untraversable_cost, robot.untraversable_cost);
                for c in table.iter().filter(|c| !c.traversable) {
                    assert!(
                        !robot.costs.contains_key(&c.name),
                        "{name}: {} listed",
                        c.name
                    );
                }
            }
        }
    }

    #[test]
    fn toml_file_and_unknown_names() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bot.toml");
        std::fs::write(&p, "name = \"bot\"\n[costs]\ndirt = 100.0\n").unwrap();
        let bot = RobotProfile::resolve(p.to_str().unwrap(), None).unwrap();
        assert_eq!(bot.costs["dirt"], 100.0);
        assert_eq!(bot.noise_std, DEFAULT_NOISE_STD);
        std::fs::write(&p, "name = \"bot\"\n[costs]\ndirt = -1.0\n").unwrap();
        let e = RobotProfile::resolve(p.to_str().unwrap(), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bot.toml") && e.contains("dirt"), "{e}");
        std::fs::write(&p, "name = \"bot\"\nnoise = 2.0\n[costs]\ndirt = 1.0\n").unwrap();
        let e = RobotProfile::resolve(p.to_str().unwrap(), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2, column 1") && e.contains("noise") && !e.contains('\n'),
            "{e}"
        );
        let e = RobotProfile::resolve("nope", None).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("rover"), "{e}");
    }

    #[test]
    fn energy_map_uses_fixed_cost_and_reports_missing() {
        let mut dirt = ClassInfo::new("dirt", [1, 1, 1], true);
        dirt.costs.insert("x".into(), 90.0);
        let table = ClassTable::new(vec![
            dirt,
            ClassInfo::new("rock", [2, 2, 2], false),
            ClassInfo::new("sand", [3, 3, 3], true),
        ])
        .unwrap();
        let rover = RobotProfile::builtin("rover").unwrap();
        let e = rover.class_costs(&table).unwrap_err().to_string();
        assert!(e.contains("sand"), "{e}");
        let from_key = RobotProfile::resolve("x", Some(&table)).unwrap();
        assert_eq!(from_key.costs.len(), 1);
        let labels = Grid::from_vec(2, 1, vec![0u8, 1]).unwrap();
        let map = from_key.energy_map(&labels, &table).unwrap();
        assert_eq!(map.as_slice(), &[90.0, 250.0]);
    }
}

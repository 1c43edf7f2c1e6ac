//! Ground-truth energy maps the way the reference builds them: per class, the total energy E
//! measured on it over the total length L driven on it, assigned to every pixel of the class.

use serde::{Deserialize, Serialize};

use crate::classes::{ClassTable, LabelMap};
use crate::error::{Error, Result};
use crate::measure::Measurements;
use crate::robot::RobotProfile;
use energymap_grid::Grid;

/// What a traversable class that occurs in the image but was never measured gets.
#[derive(Debug, Clone, Copy)]
pub enum Unmeasured<'a> {
    /// Fail with [`Error::UnmeasuredClass`].
    Error,
    /// Leave its pixels NaN (excluded from metrics).
    Nan,
    /// Use the robot profile's cost for the class (synthetic data, where it is known).
    Robot(&'a RobotProfile),
}

/// One class's E/L estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassEstimate {
    /// The class's name, as in the class table.
    pub class: String,
    /// Pixels of the class in the image.
    pub pixels: usize,
    /// Total energy measured on the class (J).
    pub energy_j: f64,
    /// Total distance measured on the class (m).
    pub length_m: f64,
    /// E/L (J/m), `None` when the class was not measured.
    pub value: Option<f32>,
}

/// A ground-truth map with the per-class figures behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// J/m per pixel; NaN on ignored classes (and on unmeasured ones under [`Unmeasured::Nan`]).
    pub map: Grid<f32>,
    /// One estimate per class of the table, in label order.
    pub classes: Vec<ClassEstimate>,
    /// Traversable classes present in the image that no measurement covered.
    pub unmeasured: Vec<String>,
}

/// Builds the reference's ground truth from measurements on a labelled image. Untraversable
/// classes get `untraversable_cost`; ignored classes NaN; `gsd_m` (m/px) only scales the
/// reported E and L.
pub fn interpolate_ground_truth(
    labels: &LabelMap,
    table: &ClassTable,
    measurements: &Measurements,
    untraversable_cost: f32,
    gsd_m: f32,
    unmeasured: Unmeasured<'_>,
) -> Result<GroundTruth> {
    if !(gsd_m.is_finite() && gsd_m > 0.0) {
        return Err(Error::InvalidValue {
            what: "ground sample distance (m/px)".into(),
            value: gsd_m as f64,
        });
    }
    if (labels.width(), labels.height()) != (measurements.width(), measurements.height()) {
        return Err(Error::SizeMismatch {
            what: "measurements vs label map".into(),
            expected: (labels.width(), labels.height()),
            found: (measurements.width(), measurements.height()),
        });
    }
    let n = table.len();
    let mut pixels = vec![0usize; n];
    for &l in labels.as_slice() {
        if (l as usize) < n {
            pixels[l as usize] += 1;
        }
    }
    let mut energy = vec![0f64; n];
    let mut length = vec![0f64; n];
    for p in measurements.points() {
        let l = *labels.get(p.x, p.y) as usize;
        if l < n {
            energy[l] += p.e as f64 * p.length_px as f64 * gsd_m as f64;
            length[l] += p.length_px as f64 * gsd_m as f64;
        }
    }
    let mut values = vec![f32::NAN; 256];
    let mut classes = Vec::with_capacity(n);
    let mut missing = Vec::new();
    for (i, c) in table.iter().enumerate() {
        let measured = (length[i] > 0.0).then(|| (energy[i] / length[i]) as f32);
        values[i] = if c.ignore {
            f32::NAN
        } else if !c.traversable {
            untraversable_cost
        } else if let Some(v) = measured {
            v
        } else if pixels[i] == 0 {
            f32::NAN
        } else {
            missing.push(c.name.clone());
            match unmeasured {
                Unmeasured::Error => {
                    return Err(Error::UnmeasuredClass {
                        class: c.name.clone(),
                    });
                }
                Unmeasured::Nan => f32::NAN,
                Unmeasured::Robot(r) => r.traversable_cost(&c.name)?,
            }
        };
        classes.push(ClassEstimate {
            class: c.name.clone(),
            pixels: pixels[i],
            energy_j: energy[i],
            length_m: length[i],
            value: measured.filter(|_| c.traversable && !c.ignore),
        });
    }
    Ok(GroundTruth {
        map: labels.map(|&l| values[l as usize]),
        classes,
        unmeasured: missing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::ClassInfo;
    use crate::measure::Measurement;

    fn table() -> ClassTable {
        let mut ignore = ClassInfo::new("void", [0, 0, 0], false);
        ignore.ignore = true;
        ClassTable::new(vec![
            ClassInfo::new("dirt", [1, 1, 1], true),
            ClassInfo::new("grass", [2, 2, 2], true),
            ClassInfo::new("rock", [3, 3, 3], false),
            ignore,
        ])
        .unwrap()
    }

    #[test]
    fn class_value_is_e_over_l_and_unmeasured_is_reported() {
        let labels = Grid::from_vec(4, 1, vec![0u8, 0, 2, 3]).unwrap();
        let m = |x, e, l| Measurement {
            x,
            y: 0,
            e,
            length_px: l,
        };
        let ms = Measurements::new(4, 1, vec![m(0, 100.0, 1.0), m(1, 130.0, 2.0)]).unwrap();
        let gt = interpolate_ground_truth(&labels, &table(), &ms, 250.0, 0.5, Unmeasured::Error)
            .unwrap();
        assert_eq!(*gt.map.get(0, 0), 120.0);
        assert_eq!(*gt.map.get(2, 0), 250.0);
        assert!(gt.map.get(3, 0).is_nan());
        assert_eq!(gt.classes[0].length_m, 1.5);
        assert!(gt.unmeasured.is_empty(), "grass is absent, so not missing");

        let labels = Grid::from_vec(4, 1, vec![0u8, 0, 1, 1]).unwrap();
        let e = interpolate_ground_truth(&labels, &table(), &ms, 250.0, 0.5, Unmeasured::Error)
            .unwrap_err();
        assert!(e.to_string().contains("grass"), "{e}");
        let gt =
            interpolate_ground_truth(&labels, &table(), &ms, 250.0, 0.5, Unmeasured::Nan).unwrap();
        assert_eq!(gt.unmeasured, vec!["grass".to_string()]);
        assert!(gt.map.get(3, 0).is_nan());
    }
}

//! An image and its transect measurements -> an energy map -> an energy-optimal path, judged by
//! driving it on the true map: the library end to end in a page.
//!
//! `cargo run --example map_and_path [-- model.bpk]`: with a checkpoint the U-Net maps (the
//! quick study writes one to `experiments/results/quick/models/early`), without one the GP
//! baseline does, which needs no training.

use energymap_data::{Environment, RobotProfile};
use energymap_data::{Sample, SampleConfig};
use energymap_pipeline::{GpPredictor, MapPredictor, UNetPredictor, drive, measured};
use energymap_planner::{Algorithm, BlockedPolicy, CostMap};
use energymap_synthetic::generate;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    energymap_model::keep_freed_memory();
    // A 256 px cornfield scene, measured by the Rover along 6-16 random transects.
    let robot = RobotProfile::builtin("rover").expect("a built-in robot");
    let sample = SampleConfig::default();
    let gsd = f64::from(sample.logging.gsd_m);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let scene = generate(Environment::Cornfield, sample.size, sample.size, 7);
    let crop = measured([Sample::measure(scene, &robot, &sample, &mut rng)?])?;
    anyhow::ensure!(
        !crop.is_empty(),
        "every transect fell on untraversable ground"
    );

    // The map: the U-Net from a checkpoint, or the GP from the measurements alone.
    let device = energymap_model::device("cpu")?;
    let predictor: Box<dyn MapPredictor> = match std::env::args().nth(1) {
        Some(model) => Box::new(UNetPredictor::load(model.as_ref(), &device, f32::NAN)?),
        None => Box::new(GpPredictor::new(7)),
    };
    let map = predictor.predict(&crop, gsd)?.remove(0);

    // Corner to corner on the predicted map, and the shortest path; where the network calls
    // the ground untraversable, it is priced at the robot's fixed cost, as the
    // reference does, so a wall of corn costs rather than blocks. The map keeps untraversable
    // as a notion of its own (`Cell::Untraversable`), not as a number.
    let policy = BlockedPolicy::HighCost(robot.untraversable_cost);
    let costs = CostMap::from_energy_map(&map, policy)?;
    let far = sample.size - 1;
    let (start, goal) = (open_near(&costs, (0, 0)), open_near(&costs, (far, far)));
    let planned = costs.energy_path(start, goal, Algorithm::AStar)?;
    let shortest = costs.shortest_path(start, goal)?;

    // What the robot would really pay: both paths driven on the true map.
    let truth = &crop.samples[0].true_energy;
    let (p, s) = (
        drive(truth, &planned.path.cells, &robot, gsd, &mut rng)?,
        drive(truth, &shortest.path.cells, &robot, gsd, &mut rng)?,
    );
    println!("map by {}", predictor.name());
    println!("energy-optimal: {:.1} m, {:.0} J", p.length_m, p.energy_j);
    println!("shortest:       {:.1} m, {:.0} J", s.length_m, s.energy_j);
    println!(
        "saved {:.1} % of the energy",
        100.0 * (1.0 - p.energy_j / s.energy_j)
    );
    Ok(())
}

/// The traversable pixel of the map nearest `corner` (the corner itself when it is open).
fn open_near(costs: &CostMap, (cx, cy): (usize, usize)) -> (usize, usize) {
    let d = |&(x, y): &(usize, usize)| x.abs_diff(cx).pow(2) + y.abs_diff(cy).pow(2);
    (0..costs.height())
        .flat_map(|y| (0..costs.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| costs.traversable(x, y))
        .min_by_key(d)
        .unwrap_or((cx, cy))
}

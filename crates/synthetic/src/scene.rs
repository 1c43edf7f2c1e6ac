//! Procedural aerial-like scenes with a terrain label per pixel, modelled on the reference's two
//! sites: a cornfield (Rover) and a garden (Husky).
//!
//! Terrain is told apart by colour *and* texture (corn rows, tyre tracks, mowing stripes,
//! concrete joints), boundaries are warped by noise, and every scene draws its own layout,
//! lighting, white balance, sun direction and shadows from its seed, so a network cannot
//! memorise positions or a single palette.

use std::f64::consts::PI;

use energymap_data::{Environment, LabelMap, Scene};

use energymap_grid::Grid;
use noise::{Fbm, MultiFractal, NoiseFn, Perlin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Generates a `width` x `height` scene; the same arguments always give the same scene.
///
/// ```
/// use energymap_data::Environment;
/// use energymap_synthetic::generate;
/// let a = generate(Environment::Cornfield, 96, 64, 7);
/// assert_eq!(a.rgb.dimensions(), (96, 64));
/// assert_eq!((a.labels.width(), a.labels.height()), (96, 64));
/// // Deterministic given the seed.
/// assert_eq!(a.rgb, generate(Environment::Cornfield, 96, 64, 7).rgb);
/// ```
pub fn generate(environment: Environment, width: usize, height: usize, seed: u64) -> Scene {
    // Each environment draws from its own stream, so equal seeds give unrelated layouts.
    let salt = match environment {
        Environment::Cornfield => 0x5ce7_e000_0000_0001,
        Environment::SimilarCornfield => 0x5ce7_e000_0000_0002,
        Environment::Garden => 0x5ce7_e000_0000_0003,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ salt);
    let ctx = Ctx::new(width, height, &mut rng);
    let (labels, mut rgb, height_map) = match environment {
        Environment::Cornfield => cornfield(&ctx, &mut rng, &CORNFIELD),
        Environment::SimilarCornfield => cornfield(&ctx, &mut rng, &SIMILAR_CORNFIELD),
        Environment::Garden => garden(&ctx, &mut rng),
    };
    cast_shadows(&mut rgb, &height_map, &ctx);
    let image = finish(&rgb, &ctx, &mut rng);
    Scene {
        environment: Some(environment),
        rgb: image,
        labels,
        classes: environment.class_table(),
    }
}

// ---------------------------------------------------------------------------------------------
// Shared machinery

type Rgb = [f32; 3];

/// Per-scene randomness shared by all layers: noise fields, sun, lighting.
struct Ctx {
    w: usize,
    h: usize,
    /// Boundary warp (two components) so that edges are irregular.
    warp: [Fbm<Perlin>; 2],
    warp_amp: f64,
    /// Fine texture, mid-scale patches and large-scale illumination.
    fine: Fbm<Perlin>,
    patch: Fbm<Perlin>,
    light: Fbm<Perlin>,
    /// Direction shadows fall, in pixels per unit object height.
    sun: (f64, f64),
}

impl Ctx {
    fn new(w: usize, h: usize, rng: &mut ChaCha8Rng) -> Self {
        let fbm = |rng: &mut ChaCha8Rng, freq: f64, oct: usize| {
            Fbm::<Perlin>::new(rng.random())
                .set_frequency(freq)
                .set_octaves(oct)
        };
        let angle = rng.random_range(0.0..2.0 * PI);
        let len = rng.random_range(0.6..1.3);
        Self {
            w,
            h,
            warp: [fbm(rng, 0.035, 3), fbm(rng, 0.035, 3)],
            warp_amp: rng.random_range(2.0..5.0),
            fine: fbm(rng, 0.45, 3),
            patch: fbm(rng, 0.04, 4),
            light: fbm(rng, 0.006, 2),
            sun: (angle.cos() * len, angle.sin() * len),
        }
    }

    /// The pixel position after the boundary warp.
    fn warped(&self, x: f64, y: f64) -> (f64, f64) {
        (
            x + self.warp_amp * self.warp[0].get([x, y]),
            y + self.warp_amp * self.warp[1].get([x, y]),
        )
    }

    fn area_factor(&self) -> f64 {
        (self.w * self.h) as f64 / (256.0 * 256.0)
    }
}

/// A gently meandering band across the scene (a road or path): signed distance of a point
/// from its centre line and the coordinate along it.
#[derive(Clone, Copy)]
struct Band {
    cx: f64,
    cy: f64,
    /// Unit direction along the band.
    tx: f64,
    ty: f64,
    half_width: f64,
    meander_amp: f64,
    meander_freq: f64,
    meander_phase: f64,
}

impl Band {
    fn random(ctx: &Ctx, rng: &mut ChaCha8Rng, angle: f64, width: f64, meander: f64) -> Self {
        Self {
            cx: rng.random_range(0.1..0.9) * ctx.w as f64,
            cy: rng.random_range(0.1..0.9) * ctx.h as f64,
            tx: angle.cos(),
            ty: angle.sin(),
            half_width: width / 2.0,
            meander_amp: meander,
            meander_freq: 2.0 * PI / rng.random_range(120.0..400.0),
            meander_phase: rng.random_range(0.0..2.0 * PI),
        }
    }

    /// (signed distance across, distance along).
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        let along = dx * self.tx + dy * self.ty;
        let across = -dx * self.ty + dy * self.tx;
        let bend = self.meander_amp * (self.meander_freq * along + self.meander_phase).sin();
        (across - bend, along)
    }
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(c: Rgb, k: f32) -> Rgb {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn jitter(rng: &mut ChaCha8Rng, c: Rgb, amount: f32) -> Rgb {
    let k = 1.0 + rng.random_range(-amount..amount);
    [
        c[0] * k * (1.0 + rng.random_range(-0.04..0.04)),
        c[1] * k * (1.0 + rng.random_range(-0.04..0.04)),
        c[2] * k * (1.0 + rng.random_range(-0.04..0.04)),
    ]
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    (t * t * (3.0 - 2.0 * t)) as f32
}

/// Darkens pixels that lie in the shadow of taller ones (heights in pixels).
fn cast_shadows(rgb: &mut Grid<Rgb>, height: &Grid<f32>, ctx: &Ctx) {
    let max_h = height.as_slice().iter().copied().fold(0.0f32, f32::max);
    if max_h <= 0.0 {
        return;
    }
    let (sx, sy) = ctx.sun;
    let steps = (max_h as f64 * sx.hypot(sy)).ceil() as usize;
    let shade = Grid::from_fn(ctx.w, ctx.h, |x, y| {
        let here = *height.get(x, y) as f64;
        // March towards the sun: a taller pixel within its shadow length shades this one.
        for s in 1..=steps {
            let t = s as f64 / sx.hypot(sy).max(1e-9);
            let (px, py) = (x as f64 - sx * t, y as f64 - sy * t);
            let (ix, iy) = (px.round() as i64, py.round() as i64);
            if !height.contains(ix, iy) {
                break;
            }
            let h = *height.get(ix as usize, iy as usize) as f64;
            if h - t > here {
                return 0.62f32;
            }
        }
        1.0
    });
    for (c, k) in rgb.as_mut_slice().iter_mut().zip(shade.as_slice()) {
        *c = scale(*c, *k);
    }
}

/// Lighting, white balance, vignetting-like illumination drift and sensor noise.
fn finish(rgb: &Grid<Rgb>, ctx: &Ctx, rng: &mut ChaCha8Rng) -> image::RgbImage {
    let gain = rng.random_range(0.82..1.18f32);
    let wb = [
        rng.random_range(0.93..1.07f32),
        1.0,
        rng.random_range(0.9..1.1f32),
    ];
    let drift = rng.random_range(0.05..0.14f32);
    let sensor = Normal::new(0.0f32, rng.random_range(2.0..5.0)).expect("valid std");
    image::RgbImage::from_fn(ctx.w as u32, ctx.h as u32, |x, y| {
        let c = rgb.get(x as usize, y as usize);
        let l = 1.0 + drift * ctx.light.get([x as f64, y as f64]) as f32;
        let px = |i: usize, rng: &mut ChaCha8Rng| {
            (c[i] * gain * wb[i] * l + sensor.sample(rng))
                .round()
                .clamp(0.0, 255.0) as u8
        };
        image::Rgb([px(0, rng), px(1, rng), px(2, rng)])
    })
}

// ---------------------------------------------------------------------------------------------
// Cornfield

/// Appearance and layout ranges of one cornfield site.
struct CornStyle {
    row_spacing: (f64, f64),
    road_width: (f64, f64),
    verge: (f64, f64),
    patch_threshold: (f64, f64),
    canopy: Rgb,
    canopy_tip: Rgb,
    soil: Rgb,
    dirt: Rgb,
    grass: Rgb,
    dry_grass: Rgb,
    corn_height: f32,
}

const CORNFIELD: CornStyle = CornStyle {
    row_spacing: (5.0, 8.0),
    road_width: (12.0, 24.0),
    verge: (2.0, 12.0),
    patch_threshold: (0.15, 0.4),
    canopy: [48.0, 98.0, 38.0],
    canopy_tip: [92.0, 130.0, 52.0],
    soil: [118.0, 94.0, 66.0],
    dirt: [178.0, 150.0, 112.0],
    grass: [92.0, 142.0, 62.0],
    dry_grass: [138.0, 150.0, 78.0],
    corn_height: 3.0,
};

const SIMILAR_CORNFIELD: CornStyle = CornStyle {
    row_spacing: (6.5, 10.0),
    road_width: (14.0, 28.0),
    verge: (3.0, 14.0),
    patch_threshold: (0.1, 0.35),
    canopy: [70.0, 108.0, 40.0],
    canopy_tip: [128.0, 138.0, 60.0],
    soil: [132.0, 100.0, 72.0],
    dirt: [164.0, 130.0, 98.0],
    grass: [110.0, 140.0, 66.0],
    dry_grass: [150.0, 146.0, 90.0],
    corn_height: 3.5,
};

const DIRT: u8 = 0;
const GRASS: u8 = 1;
const CORN: u8 = 2;

fn cornfield(
    ctx: &Ctx,
    rng: &mut ChaCha8Rng,
    style: &CornStyle,
) -> (LabelMap, Grid<Rgb>, Grid<f32>) {
    let row_angle = rng.random_range(0.0..PI);
    let spacing = rng.random_range(style.row_spacing.0..style.row_spacing.1);
    let row_phase = rng.random_range(0.0..1.0);
    let n_roads = ((rng.random_range(1.0..3.0) * ctx.area_factor().sqrt()).round() as usize).max(1);
    let mut roads: Vec<(Band, f64, f64)> = (0..n_roads)
        .map(|i| {
            // Farm roads mostly follow or cross the rows.
            let angle = match (i, rng.random_range(0..3)) {
                (0, _) | (_, 0) => row_angle,
                (_, 1) => row_angle + PI / 2.0,
                _ => rng.random_range(0.0..PI),
            };
            let width = rng.random_range(style.road_width.0..style.road_width.1);
            let meander = rng.random_range(0.0..8.0);
            let band = Band::random(ctx, rng, angle, width, meander);
            let verge_l = rng.random_range(style.verge.0..style.verge.1);
            let verge_r = rng.random_range(style.verge.0..style.verge.1);
            (band, verge_l, verge_r)
        })
        .collect();
    // Headlands: grass bands across the rows where the planter turned (no dirt core).
    for _ in 0..(rng.random_range(0.0..1.6) * ctx.area_factor().sqrt()).round() as usize {
        let mut band = Band::random(ctx, rng, row_angle + PI / 2.0, 0.0, 3.0);
        band.half_width = 0.0;
        let half = rng.random_range(8.0..22.0);
        roads.push((band, half, half));
    }
    let patch_t = rng.random_range(style.patch_threshold.0..style.patch_threshold.1);
    let tracks = rng.random_range(0.18..0.3);

    let (nx, ny) = (-row_angle.sin(), row_angle.cos());
    let labels = Grid::from_fn(ctx.w, ctx.h, |x, y| {
        let (wx, wy) = ctx.warped(x as f64, y as f64);
        let mut label = if ctx.patch.get([wx, wy]) > patch_t {
            GRASS
        } else {
            CORN
        };
        for (road, vl, vr) in &roads {
            let (d, _) = road.local(wx, wy);
            let verge = if d < 0.0 { *vl } else { *vr };
            if d.abs() < road.half_width {
                return DIRT;
            }
            if d.abs() < road.half_width + verge {
                label = GRASS;
            }
        }
        label
    });

    let mut rgb = Grid::filled(ctx.w, ctx.h, [0.0f32; 3]);
    let mut height = Grid::filled(ctx.w, ctx.h, 0.0f32);
    let canopy = jitter(rng, style.canopy, 0.08);
    let tip = jitter(rng, style.canopy_tip, 0.08);
    let soil = jitter(rng, style.soil, 0.08);
    let dirt = jitter(rng, style.dirt, 0.07);
    let grass = jitter(rng, style.grass, 0.08);
    let dry = jitter(rng, style.dry_grass, 0.08);
    for y in 0..ctx.h {
        for x in 0..ctx.w {
            let (xf, yf) = (x as f64, y as f64);
            let fine = ctx.fine.get([xf, yf]);
            let patch = ctx.patch.get([xf * 1.7 + 100.0, yf * 1.7]);
            let c = match *labels.get(x, y) {
                CORN => {
                    let u = (xf * nx + yf * ny) / spacing + row_phase;
                    let plant = 0.5 + 0.5 * (2.0 * PI * u).cos() + 0.45 * fine;
                    let leaf = smoothstep(0.35, 0.7, plant);
                    height.set(x, y, style.corn_height * leaf);
                    let leaves = mix(canopy, tip, (0.5 + 0.6 * fine) as f32);
                    let lit = 0.85 + 0.25 * (2.0 * PI * (u - 0.2)).cos() as f32;
                    mix(soil, scale(leaves, lit), leaf)
                }
                DIRT => {
                    let (_, d, along) = nearest_band(&roads, xf, yf);
                    let track = roads_track(d, along, tracks, fine);
                    let pebble = if fine > 0.55 { 1.12 } else { 1.0 };
                    scale(dirt, (1.0 + 0.08 * patch as f32 - 0.14 * track) * pebble)
                }
                _ => {
                    let g = mix(grass, dry, (0.5 + 0.9 * patch) as f32);
                    scale(g, 1.0 + 0.14 * fine as f32)
                }
            };
            rgb.set(x, y, c);
        }
    }
    (labels, rgb, height)
}

/// The band nearest to a point: (index, signed distance across, distance along).
fn nearest_band(roads: &[(Band, f64, f64)], x: f64, y: f64) -> (usize, f64, f64) {
    roads
        .iter()
        .enumerate()
        .filter(|(_, (b, _, _))| b.half_width > 0.0)
        .map(|(i, (b, _, _))| {
            let (d, a) = b.local(x, y);
            (i, d / b.half_width, a)
        })
        .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .unwrap_or((0, 1.0, 0.0))
}

/// Darkening (0..1) of two tyre tracks at relative offsets +-`offset` of the half width.
fn roads_track(d_rel: f64, along: f64, offset: f64, fine: f64) -> f32 {
    let wobble = 0.04 * (along * 0.05).sin() + 0.05 * fine;
    let t1 = (d_rel - offset - wobble).abs();
    let t2 = (d_rel + offset - wobble).abs();
    1.0 - smoothstep(0.05, 0.14, t1.min(t2))
}

// ---------------------------------------------------------------------------------------------
// Garden

const CONCRETE: u8 = 0;
const G_DIRT: u8 = 1;
const LAWN: u8 = 2;
const SHRUB: u8 = 3;
const BUILDING: u8 = 4;

struct Rect {
    cx: f64,
    cy: f64,
    ux: f64,
    uy: f64,
    hw: f64,
    hh: f64,
}

impl Rect {
    fn random(ctx: &Ctx, rng: &mut ChaCha8Rng, size: (f64, f64)) -> Self {
        let a = rng.random_range(0.0..PI);
        Self {
            cx: rng.random_range(0.0..1.0) * ctx.w as f64,
            cy: rng.random_range(0.0..1.0) * ctx.h as f64,
            ux: a.cos(),
            uy: a.sin(),
            hw: rng.random_range(size.0..size.1) / 2.0,
            hh: rng.random_range(size.0..size.1) / 2.0,
        }
    }

    /// Local coordinates relative to the half sizes (inside when both are within [-1, 1]).
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        (
            (dx * self.ux + dy * self.uy) / self.hw,
            (-dx * self.uy + dy * self.ux) / self.hh,
        )
    }

    fn contains(&self, x: f64, y: f64) -> bool {
        let (u, v) = self.local(x, y);
        u.abs() <= 1.0 && v.abs() <= 1.0
    }
}

struct Shrub {
    x: f64,
    y: f64,
    r: f64,
    lobes: f64,
    phase: f64,
}

fn garden(ctx: &Ctx, rng: &mut ChaCha8Rng) -> (LabelMap, Grid<Rgb>, Grid<f32>) {
    let layout = GardenLayout::random(ctx, rng);
    paint_garden(ctx, layout)
}

/// What a garden holds and its colours, drawn before any pixel is painted.
struct GardenLayout {
    stripe_angle: f64,
    stripe_period: f64,
    road: Option<Band>,
    paths: Vec<Band>,
    patios: Vec<Rect>,
    buildings: Vec<Rect>,
    shrubs: Vec<Shrub>,
    roofs: Vec<Rgb>,
    building_h: Vec<f32>,
    lawn: Rgb,
    lawn_dry: Rgb,
    concrete: Rgb,
    dirt: Rgb,
    leaf: Rgb,
    leaf_lit: Rgb,
    joint: f64,
}

impl GardenLayout {
    fn random(ctx: &Ctx, rng: &mut ChaCha8Rng) -> Self {
        let af = ctx.area_factor();
        let count =
            |rng: &mut ChaCha8Rng, lo: f64, hi: f64| (rng.random_range(lo..hi) * af).round();
        let stripe_angle = rng.random_range(0.0..PI);
        let stripe_period = rng.random_range(14.0..28.0);
        let road = rng.random_bool(0.95).then(|| {
            let a = rng.random_range(0.0..PI);
            let (width, meander) = (rng.random_range(10.0..18.0), rng.random_range(5.0..25.0));
            Band::random(ctx, rng, a, width, meander)
        });
        let grid_angle = rng.random_range(0.0..PI);
        let paths: Vec<Band> = (0..count(rng, 1.0, 3.6).max(1.0) as usize)
            .map(|_| {
                let a = grid_angle + if rng.random_bool(0.5) { 0.0 } else { PI / 2.0 };
                let width = rng.random_range(5.0..11.0);
                Band::random(ctx, rng, a, width, 0.0)
            })
            .collect();
        let patios: Vec<Rect> = (0..count(rng, 0.0, 1.6) as usize)
            .map(|_| Rect::random(ctx, rng, (18.0, 45.0)))
            .collect();
        let buildings: Vec<Rect> = (0..count(rng, 0.0, 2.4) as usize)
            .map(|_| Rect::random(ctx, rng, (28.0, 70.0)))
            .collect();
        let shrubs: Vec<Shrub> = (0..count(rng, 6.0, 18.0) as usize)
            .map(|_| Shrub {
                x: rng.random_range(0.0..1.0) * ctx.w as f64,
                y: rng.random_range(0.0..1.0) * ctx.h as f64,
                r: rng.random_range(4.0..13.0),
                lobes: rng.random_range(3.0..7.0f64).round(),
                phase: rng.random_range(0.0..2.0 * PI),
            })
            .collect();
        let roof = [
            [168.0, 86.0, 62.0],
            [122.0, 122.0, 128.0],
            [74.0, 72.0, 82.0],
            [196.0, 190.0, 176.0],
        ];
        let roofs: Vec<Rgb> = buildings
            .iter()
            .map(|_| {
                let base = roof[rng.random_range(0..roof.len())];
                jitter(rng, base, 0.08)
            })
            .collect();
        let building_h: Vec<f32> = buildings
            .iter()
            .map(|_| rng.random_range(8.0..16.0))
            .collect();
        let lawn = jitter(rng, [86.0, 138.0, 60.0], 0.08);
        let lawn_dry = jitter(rng, [126.0, 146.0, 74.0], 0.08);
        let concrete = jitter(rng, [178.0, 176.0, 170.0], 0.06);
        let dirt = jitter(rng, [160.0, 128.0, 92.0], 0.07);
        let leaf = jitter(rng, [40.0, 76.0, 36.0], 0.08);
        let leaf_lit = jitter(rng, [74.0, 112.0, 50.0], 0.08);
        let joint = rng.random_range(10.0..16.0);
        Self {
            stripe_angle,
            stripe_period,
            road,
            paths,
            patios,
            buildings,
            shrubs,
            roofs,
            building_h,
            lawn,
            lawn_dry,
            concrete,
            dirt,
            leaf,
            leaf_lit,
            joint,
        }
    }
}

fn paint_garden(ctx: &Ctx, layout: GardenLayout) -> (LabelMap, Grid<Rgb>, Grid<f32>) {
    let GardenLayout {
        stripe_angle,
        stripe_period,
        road,
        paths,
        patios,
        buildings,
        shrubs,
        roofs,
        building_h,
        lawn,
        lawn_dry,
        concrete,
        dirt,
        leaf,
        leaf_lit,
        joint,
    } = layout;
    let mut labels = Grid::filled(ctx.w, ctx.h, LAWN);
    let mut rgb = Grid::filled(ctx.w, ctx.h, [0.0f32; 3]);
    let mut height = Grid::filled(ctx.w, ctx.h, 0.0f32);
    let (sx, sy) = (stripe_angle.cos(), stripe_angle.sin());
    for y in 0..ctx.h {
        for x in 0..ctx.w {
            let (xf, yf) = (x as f64, y as f64);
            let (wx, wy) = ctx.warped(xf, yf);
            let fine = ctx.fine.get([xf, yf]);
            let patch = ctx.patch.get([xf * 1.5, yf * 1.5 + 50.0]);
            // Lawn with mowing stripes.
            let stripe = if ((xf * sx + yf * sy) / stripe_period).rem_euclid(1.0) < 0.5 {
                1.06
            } else {
                0.95
            };
            let mut label = LAWN;
            let mut c = scale(mix(lawn, lawn_dry, (0.4 + 0.8 * patch) as f32), stripe);
            c = scale(c, 1.0 + 0.12 * fine as f32);
            if let Some(r) = &road {
                let (d, _) = r.local(wx, wy);
                if d.abs() < r.half_width {
                    label = G_DIRT;
                    let rut = roads_track(d / r.half_width, 0.0, 0.3, fine);
                    c = scale(
                        dirt,
                        1.0 + 0.1 * patch as f32 + 0.08 * fine as f32 - 0.1 * rut,
                    );
                }
            }
            // Paths are laid, so their edges are straight: no boundary warp.
            let on_path = paths
                .iter()
                .find(|p| p.local(xf, yf).0.abs() < p.half_width);
            let on_patio = patios.iter().find(|p| p.contains(xf, yf));
            if on_path.is_some() || on_patio.is_some() {
                label = CONCRETE;
                let along = on_path.map_or_else(
                    || on_patio.map_or(0.0, |p| p.local(xf, yf).0 * p.hw),
                    |p| p.local(xf, yf).1,
                );
                let seam = if along.rem_euclid(joint) < 1.0 {
                    0.82
                } else {
                    1.0
                };
                c = scale(
                    concrete,
                    seam * (1.0 + 0.05 * fine as f32 + 0.06 * patch as f32),
                );
            }
            if let Some((i, b)) = buildings
                .iter()
                .enumerate()
                .find(|(_, b)| b.contains(xf, yf))
            {
                label = BUILDING;
                let (u, _) = b.local(xf, yf);
                // Two roof faces either side of the ridge, lit differently.
                let face = if u < 0.0 { 1.08 } else { 0.86 };
                let ridge = if u.abs() < 0.04 { 1.15 } else { 1.0 };
                c = scale(roofs[i], face * ridge * (1.0 + 0.04 * fine as f32));
                height.set(x, y, building_h[i]);
            }
            for s in &shrubs {
                let (dx, dy) = (wx - s.x, wy - s.y);
                let a = dy.atan2(dx);
                let r = s.r * (1.0 + 0.18 * (s.lobes * a + s.phase).sin());
                let d = dx.hypot(dy) / r;
                if d < 1.0 && label != BUILDING {
                    label = SHRUB;
                    let lit = (0.5 - 0.5 * (dx * ctx.sun.0 + dy * ctx.sun.1) / s.r) as f32;
                    let foliage = mix(leaf, leaf_lit, lit + 0.3 * fine as f32);
                    c = scale(foliage, 1.0 + 0.18 * fine as f32);
                    height.set(x, y, (s.r * (1.0 - d * d).sqrt()) as f32 * 0.8);
                }
            }
            labels.set(x, y, label);
            rgb.set(x, y, c);
        }
    }
    (labels, rgb, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crop_is_the_window_of_image_and_labels() {
        let s = generate(Environment::Garden, 64, 48, 3);
        let c = s.crop(10, 5, 32, 40).unwrap();
        assert_eq!((c.labels.width(), c.labels.height()), (32, 40));
        assert_eq!(c.rgb.dimensions(), (32, 40));
        for (x, y) in [(0, 0), (31, 39), (7, 20)] {
            assert_eq!(c.labels.get(x, y), s.labels.get(x + 10, y + 5));
            assert_eq!(
                c.rgb.get_pixel(x as u32, y as u32),
                s.rgb.get_pixel(x as u32 + 10, y as u32 + 5)
            );
        }
        assert_eq!(c.environment, s.environment);
        assert!(s.crop(40, 0, 32, 32).is_none(), "leaves the scene");
    }

    #[test]
    fn same_seed_same_scene_other_seed_other_layout() {
        for env in Environment::ALL {
            let a = generate(env, 96, 64, 11);
            let b = generate(env, 96, 64, 11);
            let c = generate(env, 96, 64, 12);
            assert_eq!(a.rgb, b.rgb);
            assert_eq!(a.labels, b.labels);
            assert_ne!(a.labels, c.labels, "{env:?}: layouts must vary");
            assert_eq!((a.labels.width(), a.labels.height()), (96, 64));
        }
    }

    #[test]
    fn every_class_occurs_across_a_few_scenes() {
        for env in Environment::ALL {
            let table = env.class_table();
            let mut seen = vec![0usize; table.len()];
            for seed in 0..6 {
                let s = generate(env, 128, 128, seed);
                for &l in s.labels.as_slice() {
                    seen[l as usize] += 1;
                }
            }
            for (i, n) in seen.iter().enumerate() {
                assert!(
                    *n > 0,
                    "{env:?}: class {} never drawn",
                    table.get(i as u8).unwrap().name
                );
            }
        }
    }

    #[test]
    fn classes_differ_in_mean_colour() {
        let s = generate(Environment::Cornfield, 256, 256, 3);
        let mut sum = [[0f64; 3]; 3];
        let mut n = [0f64; 3];
        for (x, y, &l) in s.labels.iter_xy() {
            let p = s.rgb.get_pixel(x as u32, y as u32).0;
            for k in 0..3 {
                sum[l as usize][k] += p[k] as f64;
            }
            n[l as usize] += 1.0;
        }
        let mean = |i: usize| sum[i].map(|v| v / n[i].max(1.0));
        let (dirt, corn) = (mean(0), mean(2));
        assert!(dirt[0] > corn[0] + 30.0, "dirt {dirt:?} vs corn {corn:?}");
    }
}

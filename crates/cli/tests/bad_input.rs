//! Bad and odd inputs across every subcommand, table-driven. Each case must fail with exit
//! code 1, print exactly one line on stderr naming the culprit (file, row, column or flag),
//! not panic, and leave its folder exactly as it was (no new, no half-written file).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// One bad input: files to lay out, the command line (`@` stands for the case's folder), and
/// what stderr must name.
struct Case {
    name: &'static str,
    files: &'static [(&'static str, Fixture)],
    args: &'static [&'static str],
    names: &'static [&'static str],
}

/// What a fixture file holds.
#[derive(Clone, Copy)]
enum Fixture {
    Text(&'static str),
    Bytes(&'static [u8]),
    /// A 40x30 RGB PNG.
    Image,
    /// An 8x8 RGB PNG.
    SmallImage,
    /// A float32 `.npy` header declaring `shape`, with 16 bytes of data.
    NpyHeader {
        shape: &'static str,
    },
    /// A 40x30 float32 TIFF energy map, 150 J/m, with untraversable (NaN) column 20 in rows
    /// 0..30 when `wall`, and NaN at pixel (2, 2) when `hole`.
    Map {
        wall: bool,
        hole: bool,
    },
    /// A folder (where a command would write a file).
    Dir,
    /// A telemetry log of 40 rows at 5 Hz in the given time unit's multiplier.
    Log {
        seconds_per_unit: f64,
    },
    /// A labelled folder: one 32x32 image, its `mask` px square mask, and `classes.toml` text.
    Labelled {
        classes: &'static str,
        mask: u32,
    },
    /// A 40x30 RGB TIFF (an image where an energy map belongs).
    RgbTiff,
    /// `rows` valid measurement rows, then `bad` as the last row.
    ManyRows {
        rows: usize,
        bad: &'static str,
    },
    /// A ROS 2 recording (file or folder) from $ENERGYMAP_ROS_FIXTURES, which `.ci/run`
    /// writes with independent writers; cases needing one are skipped outside CI without it.
    Ros(&'static str),
}

/// `ingest --bag @/<fixture>` of a 40x30 image at 0.1 m/px, then `extra`.
macro_rules! bag_case {
    ($name:expr, $fixture:expr, [$($extra:expr),*], $names:expr) => {
        Case {
            name: $name,
            files: &[($fixture, Fixture::Ros($fixture)), ("img.png", Fixture::Image)],
            args: &["ingest", "--bag", concat!("@/", $fixture), "--image", "@/img.png", "--gsd", "0.1",
                "--out", "@/m.csv" $(, $extra)*],
            names: $names,
        }
    };
}

const CLASSES: &str =
    "[[class]]\nname = \"dirt\"\nrgb = [10, 20, 30]\ntraversable = true\nrover = 117.0\n";

const CASES: &[Case] = &[
    bag_case!(
        "bag not an MCAP",
        "not_a_bag.mcap",
        [],
        &["bag", "corrupt or truncated MCAP"]
    ),
    bag_case!(
        "bag truncated",
        "truncated.mcap",
        [],
        &["truncated.mcap", "ended in the middle of a record"]
    ),
    bag_case!(
        "bag not a database",
        "not_a_bag.db3",
        [],
        &["bag", "sqlite3"]
    ),
    bag_case!(
        "bag without a position topic",
        "no_pose_mcap",
        [],
        &["no position topic", "/chatter"]
    ),
    bag_case!(
        "bag topic without messages",
        "empty_pose_sqlite3",
        [],
        &["/odom", "no messages"]
    ),
    bag_case!(
        "bag clock backwards",
        "backwards_mcap",
        [],
        &[
            "/battery",
            "backwards",
            "message 601",
            "12.103456974 s -> 1734500006.123"
        ]
    ),
    bag_case!(
        "bag two battery topics",
        "two_power_mcap",
        [],
        &["/battery2", "--power-topic"]
    ),
    bag_case!(
        "bag topic of an unknown type",
        "drive_mcap",
        ["--pose-topic", "/chatter"],
        &["/chatter", "std_msgs/msg/String", "not a position type"]
    ),
    bag_case!(
        "bag topic missing",
        "drive_mcap",
        ["--power-topic", "/nope"],
        &["--power-topic /nope", "/battery"]
    ),
    bag_case!(
        "bag GPS fixes read as metres",
        "gps_mcap",
        [],
        &["/gps/fix", "--units lonlat"]
    ),
    bag_case!(
        "bag odometry read as lonlat",
        "drive_mcap",
        ["--units", "lonlat"],
        &["--units lonlat"]
    ),
    Case {
        name: "bag-info of a text file",
        files: &[("notes.txt", Fixture::Text("hello"))],
        args: &["bag-info", "@/notes.txt"],
        names: &["notes.txt", ".mcap or .db3"],
    },
    Case {
        name: "bag and telemetry together",
        files: &[
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1.0,
                },
            ),
            ("img.png", Fixture::Image),
        ],
        args: &[
            "ingest",
            "--bag",
            "@/log.csv",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--out",
            "@/m.csv",
        ],
        names: &["--bag", "--telemetry"],
    },
    Case {
        name: "export nav2 with a negative top cost",
        files: &[(
            "map.tif",
            Fixture::Map {
                wall: true,
                hole: false,
            },
        )],
        args: &[
            "export",
            "nav2",
            "--map",
            "@/map.tif",
            "--out",
            "@/nav",
            "--top-cost",
            "-5",
        ],
        names: &["--top-cost"],
    },
    Case {
        name: "export nav2 path off the map",
        files: &[
            (
                "map.tif",
                Fixture::Map {
                    wall: false,
                    hole: false,
                },
            ),
            ("p.csv", Fixture::Text("x_px,y_px\n5,5\n50,5\n")),
            ("p.waypoints.csv", Fixture::Text("index,x_px,y_px\n0,5,5\n")),
        ],
        args: &[
            "export",
            "nav2",
            "--map",
            "@/map.tif",
            "--path",
            "@/p.csv",
            "--out",
            "@/nav",
        ],
        names: &["p.csv", "row 2", "outside the 40x30 map"],
    },
    Case {
        name: "export nav2 of a corrupt map",
        files: &[("map.npy", Fixture::Bytes(b"not npy"))],
        args: &["export", "nav2", "--map", "@/map.npy", "--out", "@/nav"],
        names: &["map.npy"],
    },
    Case {
        name: "predict shard out of range",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,150\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/e.tif",
            "--shard",
            "4/4",
        ],
        names: &["--shard", "4/4"],
    },
    Case {
        name: "predict shard with the GP",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,150\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/e.tif",
            "--shard",
            "1/4",
        ],
        names: &["GP", "shard"],
    },
    Case {
        name: "mosaic of a piece without its manifest",
        files: &[(
            "p0.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &["mosaic", "--out", "@/all.tif", "@/p0.tif"],
        names: &["p0.tif", "p0.shard.json"],
    },
    Case {
        name: "mosaic of a broken manifest",
        files: &[
            (
                "p0.tif",
                Fixture::Map {
                    wall: false,
                    hole: false,
                },
            ),
            ("p0.shard.json", Fixture::Text("{\"shard\": 0}")),
        ],
        args: &["mosaic", "--out", "@/all.tif", "@/p0.tif"],
        names: &["p0.shard.json", "not a shard manifest"],
    },
    // --- plan: energy maps, endpoints, numeric flags, outputs
    Case {
        name: "npy whose declared shape overflows when multiplied",
        files: &[(
            "huge.npy",
            Fixture::NpyHeader {
                shape: "(18446744073709551615, 18446744073709551615)",
            },
        )],
        args: &[
            "plan",
            "--map",
            "@/huge.npy",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["huge.npy", "shape"],
    },
    Case {
        name: "npy of garbage",
        files: &[("bad.npy", Fixture::Bytes(b"\x93NUMPY garbage"))],
        args: &[
            "plan",
            "--map",
            "@/bad.npy",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["bad.npy"],
    },
    Case {
        name: "TIFF of garbage",
        files: &[("bad.tif", Fixture::Bytes(b"II*\0garbage"))],
        args: &[
            "plan",
            "--map",
            "@/bad.tif",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["bad.tif"],
    },
    Case {
        name: "missing map",
        files: &[],
        args: &[
            "plan",
            "--map",
            "@/absent.tif",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["absent.tif"],
    },
    Case {
        name: "start far outside the map",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "1e30,0", "--to", "1,1", "--out", "@/p.csv",
        ],
        names: &["--from", "1e30"],
    },
    Case {
        name: "goal outside the map in metres",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--metres", "--gsd", "0.1", "--from", "0,0", "--to", "5,1",
            "--out", "@/p.csv",
        ],
        names: &["--to", "5,1 m"],
    },
    Case {
        name: "start inside an obstacle",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: true,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "2,2", "--to", "30,20", "--out", "@/p.csv",
        ],
        names: &["start", "untraversable"],
    },
    Case {
        name: "unreachable goal",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: true,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "2,2", "--to", "30,20", "--out", "@/p.csv",
        ],
        names: &["unreachable"],
    },
    Case {
        name: "background image of the wrong size, found before the path is written",
        files: &[
            (
                "m.tif",
                Fixture::Map {
                    wall: false,
                    hole: false,
                },
            ),
            ("small.png", Fixture::SmallImage),
        ],
        args: &[
            "plan",
            "--map",
            "@/m.tif",
            "--from",
            "0,0",
            "--to",
            "30,20",
            "--image",
            "@/small.png",
            "--out",
            "@/p.csv",
        ],
        names: &["--image", "small.png", "40x30"],
    },
    Case {
        name: "plan --out naming the picture",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "0,0", "--to", "30,20", "--out", "@/p.png",
        ],
        names: &["--out", "p.png"],
    },
    Case {
        name: "plan picture cannot be written: no CSV either",
        files: &[
            (
                "m.tif",
                Fixture::Map {
                    wall: false,
                    hole: false,
                },
            ),
            ("p.png", Fixture::Dir),
        ],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "0,0", "--to", "30,20", "--out", "@/p.csv",
        ],
        names: &["p.png", "folder"],
    },
    Case {
        name: "negative gsd",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--gsd", "-1", "--from", "0,0", "--to", "1,1", "--out",
            "@/p.csv",
        ],
        names: &["--gsd"],
    },
    Case {
        name: "NaN budget",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--budget", "NaN", "--from", "0,0", "--to", "1,1", "--out",
            "@/p.csv",
        ],
        names: &["--budget"],
    },
    Case {
        name: "negative turn cost",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan",
            "--map",
            "@/m.tif",
            "--turn-cost",
            "-3",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["--turn-cost"],
    },
    Case {
        name: "a point that is not X,Y",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "3", "--to", "1,1", "--out", "@/p.csv",
        ],
        names: &["--from"],
    },
    Case {
        name: "a required flag missing",
        files: &[(
            "m.tif",
            Fixture::Map {
                wall: false,
                hole: false,
            },
        )],
        args: &[
            "plan", "--map", "@/m.tif", "--from", "0,0", "--out", "@/p.csv",
        ],
        names: &["--to"],
    },
    // --- ingest: telemetry logs and outputs
    Case {
        name: "ingest --out naming the picture",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1.0,
                },
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.png",
        ],
        names: &["--out", "m.png"],
    },
    Case {
        name: "ingest picture cannot be written: no CSV either",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1.0,
                },
            ),
            ("m.png", Fixture::Dir),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["m.png", "folder"],
    },
    Case {
        name: "telemetry time in nanoseconds read as seconds",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1e-9,
                },
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "time unit"],
    },
    Case {
        name: "telemetry time in seconds declared as nanoseconds",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1.0,
                },
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--time-unit",
            "ns",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "time unit"],
    },
    Case {
        name: "telemetry column missing",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Text("time,x,y,voltage\n0,0,0,24\n0.2,0.1,0,24\n"),
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "current"],
    },
    Case {
        name: "telemetry row with more fields than the header",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Text("time,x,y,voltage,current\n0,0,0,24,2\n0.2,0.1,0,24,2,7,8\n"),
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "row 2", "7 fields"],
    },
    Case {
        name: "telemetry text where a number belongs",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Text("time,x,y,voltage,current\n0,0,0,24,2\n0.2,0.1,0,24,two\n"),
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "row 2", "current"],
    },
    Case {
        name: "telemetry time going backwards",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Text(
                    "time,x,y,voltage,current\n0,0,0,24,2\n0.2,0.1,0,24,2\n0.1,0.2,0,24,2\n",
                ),
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.csv", "row 3"],
    },
    Case {
        name: "telemetry file missing",
        files: &[("img.png", Fixture::Image)],
        args: &[
            "ingest",
            "--telemetry",
            "@/none.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["none.csv"],
    },
    Case {
        name: "zero gsd",
        files: &[
            ("img.png", Fixture::Image),
            (
                "log.csv",
                Fixture::Log {
                    seconds_per_unit: 1.0,
                },
            ),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.csv",
            "--image",
            "@/img.png",
            "--gsd",
            "0",
            "--out",
            "@/m.csv",
        ],
        names: &["--gsd"],
    },
    // --- predict: measurements, checkpoints, outputs
    Case {
        name: "measurement beyond f32",
        files: &[
            ("img.png", Fixture::Image),
            (
                "m.csv",
                Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n2,1,1e39\n"),
            ),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv", "row 2"],
    },
    Case {
        name: "measurement text after 10,000 numeric rows",
        files: &[
            ("img.png", Fixture::Image),
            (
                "m.csv",
                Fixture::ManyRows {
                    rows: 10_050,
                    bad: "3,4,abc",
                },
            ),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv", "row 10051", "abc"],
    },
    Case {
        name: "measurement outside the image",
        files: &[
            ("img.png", Fixture::Image),
            (
                "m.csv",
                Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n300,1,130\n"),
            ),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv", "row 2"],
    },
    Case {
        name: "empty measurement cell",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv", "row 1", "empty"],
    },
    Case {
        name: "negative untraversable cost",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--untraversable-cost",
            "-5",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["--untraversable-cost"],
    },
    Case {
        name: "overlap not below the tile",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--tile",
            "64",
            "--overlap",
            "64",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["--overlap"],
    },
    Case {
        name: "predict picture cannot be written: no map either",
        files: &[
            ("img.png", Fixture::Image),
            (
                "m.csv",
                Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n5,5,140\n"),
            ),
            ("map.png", Fixture::Dir),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["map.png", "folder"],
    },
    Case {
        name: "predict --out of an unknown format",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.png",
        ],
        names: &["--out", "map.png"],
    },
    Case {
        name: "corrupt checkpoint description",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
            ("run/model.bpk", Fixture::Bytes(b"weights")),
            (
                "run/model.bpk.json",
                Fixture::Text("{\"format\": \"energymap-checkpoint\", \"config\": "),
            ),
        ],
        args: &[
            "predict",
            "--model",
            "@/run",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["model.bpk"],
    },
    Case {
        name: "checkpoint asking for an impossible network",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
            ("run/model.bpk", Fixture::Bytes(b"weights")),
            (
                "run/model.bpk.json",
                Fixture::Text(
                    "{\"format\": \"energymap-unet\", \"config\": {\"base_width\": 512, \"depth\": 10, \"fusion\": \"early\"}, \"step\": 0}",
                ),
            ),
        ],
        args: &[
            "predict",
            "--model",
            "@/run",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["model.bpk"],
    },
    // --- train, finetune, eval: robots, classes, numeric flags
    Case {
        name: "NaN step size",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--lr", "NaN", "--out", "@/run",
        ],
        names: &["--lr"],
    },
    Case {
        name: "zero batch",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--batch", "0", "--out", "@/run",
        ],
        names: &["--batch"],
    },
    Case {
        name: "zero steps",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--steps", "0", "--out", "@/run",
        ],
        names: &["--steps"],
    },
    Case {
        name: "misspelt key in a robot profile",
        files: &[
            (
                "data",
                Fixture::Labelled {
                    classes: CLASSES,
                    mask: 32,
                },
            ),
            (
                "bot.toml",
                Fixture::Text("name = \"bot\"\nnois_std = 3.0\n[costs]\ndirt = 100.0\n"),
            ),
        ],
        args: &[
            "train",
            "--data",
            "@/data",
            "--robot",
            "@/bot.toml",
            "--size",
            "32",
            "--depth",
            "2",
            "--out",
            "@/run",
        ],
        names: &["bot.toml", "line 2", "nois_std"],
    },
    Case {
        name: "robot profile that is not TOML",
        files: &[
            (
                "data",
                Fixture::Labelled {
                    classes: CLASSES,
                    mask: 32,
                },
            ),
            (
                "bot.toml",
                Fixture::Text("name = \"bot\"\n[costs\ndirt = 100.0\n"),
            ),
        ],
        args: &[
            "train",
            "--data",
            "@/data",
            "--robot",
            "@/bot.toml",
            "--size",
            "32",
            "--depth",
            "2",
            "--out",
            "@/run",
        ],
        names: &["bot.toml", "line 2"],
    },
    Case {
        name: "robot profile with a negative cost",
        files: &[
            (
                "data",
                Fixture::Labelled {
                    classes: CLASSES,
                    mask: 32,
                },
            ),
            (
                "bot.toml",
                Fixture::Text("name = \"bot\"\n[costs]\ndirt = -100.0\n"),
            ),
        ],
        args: &[
            "train",
            "--data",
            "@/data",
            "--robot",
            "@/bot.toml",
            "--size",
            "32",
            "--depth",
            "2",
            "--out",
            "@/run",
        ],
        names: &["bot.toml", "dirt"],
    },
    Case {
        name: "classes.toml with an unknown top-level key",
        files: &[(
            "data",
            Fixture::Labelled {
                mask: 32,
                classes: "colour_space = \"srgb\"\n[[class]]\nname = \"dirt\"\nrgb = [10, 20, 30]\ntraversable = true\nrover = 117.0\n",
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--out", "@/run",
        ],
        names: &["classes.toml", "colour_space"],
    },
    Case {
        name: "classes.toml with a misspelt flag",
        files: &[(
            "data",
            Fixture::Labelled {
                mask: 32,
                classes: "[[class]]\nname = \"dirt\"\nrgb = [10, 20, 30]\ntraversible = true\nrover = 117.0\n",
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--out", "@/run",
        ],
        names: &["classes.toml", "traversable"],
    },
    Case {
        name: "classes.toml that is not TOML",
        files: &[(
            "data",
            Fixture::Labelled {
                mask: 32,
                classes: "[[class]\nname = \"dirt\"\n",
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--out", "@/run",
        ],
        names: &["classes.toml", "line 1"],
    },
    Case {
        name: "missing data folder",
        files: &[],
        args: &[
            "train", "--data", "@/nodata", "--robot", "rover", "--size", "32", "--depth", "2",
            "--out", "@/run",
        ],
        names: &["nodata"],
    },
    Case {
        name: "unknown robot",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "eval", "--method", "gp", "--data", "@/data", "--robot", "segway", "--size", "32",
        ],
        names: &["segway"],
    },
    Case {
        name: "finetune from a missing checkpoint",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "finetune", "--model", "@/none", "--data", "@/data", "--robot", "rover", "--size",
            "32", "--images", "1", "--out", "@/ft",
        ],
        names: &["none"],
    },
    Case {
        name: "width beyond the range",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--width", "100000", "--out", "@/run",
        ],
        names: &["--width"],
    },
    Case {
        name: "an RGB image where the energy map belongs",
        files: &[("rgb.tif", Fixture::RgbTiff)],
        args: &[
            "plan",
            "--map",
            "@/rgb.tif",
            "--from",
            "0,0",
            "--to",
            "1,1",
            "--out",
            "@/p.csv",
        ],
        names: &["rgb.tif", "single-band float32"],
    },
    Case {
        name: "telemetry Parquet that is not Parquet",
        files: &[
            ("img.png", Fixture::Image),
            ("log.parquet", Fixture::Text("time,x\n1,2\n")),
        ],
        args: &[
            "ingest",
            "--telemetry",
            "@/log.parquet",
            "--image",
            "@/img.png",
            "--gsd",
            "0.1",
            "--out",
            "@/m.csv",
        ],
        names: &["log.parquet"],
    },
    Case {
        name: "empty measurements file",
        files: &[("img.png", Fixture::Image), ("m.csv", Fixture::Text(""))],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv"],
    },
    Case {
        name: "a GP from one measurement",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
        ],
        args: &[
            "predict",
            "--method",
            "gp",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["m.csv", "at least 2"],
    },
    Case {
        name: "a model folder without a checkpoint",
        files: &[
            ("img.png", Fixture::Image),
            ("m.csv", Fixture::Text("x_px,y_px,e_j_per_m\n1,1,120\n")),
            ("run", Fixture::Dir),
        ],
        args: &[
            "predict",
            "--model",
            "@/run",
            "--image",
            "@/img.png",
            "--measurements",
            "@/m.csv",
            "--out",
            "@/map.tif",
        ],
        names: &["model.bpk.json", "not found"],
    },
    Case {
        name: "a mask of another size than its image",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 16,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--robot", "rover", "--size", "32", "--depth", "2",
            "--out", "@/run",
        ],
        names: &["masks/a.png", "(16, 16)"],
    },
    Case {
        name: "a validation folder that does not exist",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "train", "--data", "@/data", "--val", "@/nope", "--robot", "rover", "--size", "32",
            "--depth", "2", "--out", "@/run",
        ],
        names: &["nope"],
    },
    Case {
        name: "an empty robot name",
        files: &[(
            "data",
            Fixture::Labelled {
                classes: CLASSES,
                mask: 32,
            },
        )],
        args: &[
            "eval", "--method", "gp", "--data", "@/data", "--robot", "", "--size", "32",
        ],
        names: &["unknown robot ''"],
    },
    Case {
        name: "dataset --out naming a file",
        files: &[("afile", Fixture::Text("not a folder"))],
        args: &[
            "dataset",
            "--size",
            "32",
            "--counts",
            "1,0,0,0,0",
            "--out",
            "@/afile",
        ],
        names: &["afile"],
    },
    // --- dataset
    Case {
        name: "dataset into a non-empty folder",
        files: &[("ds/old.png", Fixture::Image)],
        args: &[
            "dataset",
            "--size",
            "32",
            "--counts",
            "1,1,1,1,1",
            "--out",
            "@/ds",
        ],
        names: &["--out", "not empty", "--replace"],
    },
    Case {
        name: "dataset too small",
        files: &[],
        args: &["dataset", "--size", "5", "--out", "@/ds"],
        names: &["--size"],
    },
];

#[test]
fn every_bad_input_is_one_line_exit_1_and_writes_nothing() {
    let mut failures = Vec::new();
    let ros = ros_fixtures();
    for case in CASES {
        let needs_ros = case.files.iter().any(|(_, f)| matches!(f, Fixture::Ros(_)));
        if needs_ros && ros.is_none() {
            eprintln!("{}: skipped (no ROS fixtures)", case.name);
            continue;
        }
        let dir = tempfile::tempdir().unwrap();
        for (name, fixture) in case.files {
            lay_out(&dir.path().join(name), *fixture);
        }
        let before = listing(dir.path());
        let args: Vec<String> = case
            .args
            .iter()
            .map(|a| a.replace('@', &dir.path().display().to_string()))
            .collect();
        let out = Command::cargo_bin("energymap")
            .unwrap()
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        let mut wrong = Vec::new();
        if out.status.code() != Some(1) {
            wrong.push(format!("exit code {:?}", out.status.code()));
        }
        if lines.len() != 1 || !lines[0].starts_with("error: ") {
            wrong.push(format!("{} lines on stderr", lines.len()));
        }
        if stderr.contains("panicked") {
            wrong.push("a panic".into());
        }
        for needle in case.names {
            if !stderr.contains(needle) {
                wrong.push(format!("no {needle:?}"));
            }
        }
        let after = listing(dir.path());
        if after != before {
            let new: Vec<_> = after.keys().filter(|k| !before.contains_key(*k)).collect();
            wrong.push(format!("files changed or added: {new:?}"));
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{}: {}; stderr {stderr:?}",
                case.name,
                wrong.join(", ")
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases wrong:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}

/// Every file under `root` with its size and modification time.
fn listing(root: &Path) -> BTreeMap<PathBuf, (u64, std::time::SystemTime)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let e = e.unwrap();
            let meta = e.metadata().unwrap();
            if meta.is_dir() {
                stack.push(e.path());
            }
            out.insert(
                e.path().strip_prefix(root).unwrap().to_path_buf(),
                (
                    if meta.is_dir() { 0 } else { meta.len() },
                    meta.modified().unwrap(),
                ),
            );
        }
    }
    out
}

fn lay_out(path: &Path, fixture: Fixture) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    match fixture {
        Fixture::Text(t) => std::fs::write(path, t).unwrap(),
        Fixture::Bytes(b) => std::fs::write(path, b).unwrap(),
        Fixture::Image => image_40x30().save(path).unwrap(),
        Fixture::SmallImage => image::RgbImage::new(8, 8).save(path).unwrap(),
        Fixture::NpyHeader { shape } => {
            let mut header =
                format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            while (10 + header.len() + 1) % 64 != 0 {
                header.push(' ');
            }
            header.push('\n');
            let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
            bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
            bytes.extend_from_slice(header.as_bytes());
            bytes.extend_from_slice(&[0u8; 16]);
            std::fs::write(path, bytes).unwrap();
        }
        Fixture::Map { wall, hole } => {
            let map = energymap_grid::Grid::from_fn(40, 30, |x, y| {
                if (wall && x == 20) || (hole && (x, y) == (2, 2)) {
                    f32::NAN
                } else {
                    150.0
                }
            });
            energymap_geo::write_energy_map(path, &map, None).unwrap();
        }
        Fixture::Dir => std::fs::create_dir_all(path).unwrap(),
        Fixture::Log { seconds_per_unit } => {
            let mut csv = String::from("time,x,y,voltage,current\n");
            for k in 0..40 {
                let t = k as f64 * 0.2 / seconds_per_unit;
                csv.push_str(&format!("{t},{},1.0,24,2\n", 0.2 + k as f64 * 0.05));
            }
            std::fs::write(path, csv).unwrap();
        }
        Fixture::RgbTiff => image_40x30().save(path).unwrap(),
        Fixture::Labelled { classes, mask } => {
            std::fs::create_dir_all(path.join("images")).unwrap();
            std::fs::create_dir_all(path.join("masks")).unwrap();
            image::RgbImage::from_pixel(32, 32, image::Rgb([90, 120, 60]))
                .save(path.join("images/a.png"))
                .unwrap();
            image::RgbImage::from_pixel(mask, mask, image::Rgb([10, 20, 30]))
                .save(path.join("masks/a.png"))
                .unwrap();
            std::fs::write(path.join("classes.toml"), classes).unwrap();
        }
        Fixture::Ros(name) => {
            let from = ros_fixtures()
                .expect("checked before laying out")
                .join(name);
            copy_tree(&from, path);
        }
        Fixture::ManyRows { rows, bad } => {
            let mut csv = String::from("x_px,y_px,e_j_per_m\n");
            for k in 0..rows {
                csv.push_str(&format!("{},{},{}\n", k % 40, (k / 40) % 30, 100 + k % 50));
            }
            csv.push_str(bad);
            csv.push('\n');
            std::fs::write(path, csv).unwrap();
        }
    }
}

/// $ENERGYMAP_ROS_FIXTURES, required under CI.
fn ros_fixtures() -> Option<PathBuf> {
    match std::env::var_os("ENERGYMAP_ROS_FIXTURES") {
        Some(d) => Some(PathBuf::from(d)),
        None if std::env::var_os("CI").is_none() => None,
        None => panic!("ENERGYMAP_ROS_FIXTURES is required under CI (.ci/run writes it)"),
    }
}

fn copy_tree(from: &Path, to: &Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &to.join(e.file_name()));
        }
    } else {
        std::fs::copy(from, to).unwrap();
    }
}

fn image_40x30() -> image::RgbImage {
    image::RgbImage::from_fn(40, 30, |x, y| {
        image::Rgb([(x * 5) as u8, (y * 7) as u8, 90])
    })
}

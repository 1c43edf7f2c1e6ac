//! Range-checked parsers for numeric flags: a bad value is refused while the command line is
//! read, with the flag's name, before anything is opened or written.

use std::ops::RangeInclusive;

/// A finite number greater than zero (a ground sample distance, a step size, a tile budget).
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a positive number"))
    }
}

/// [`positive_f64`] as f32, refusing values beyond f32's range.
pub fn positive_f32(s: &str) -> Result<f32, String> {
    positive_f64(s).and_then(to_f32)
}

/// A finite number at or above zero (a cost in J/m, a turn energy).
pub fn non_negative_f64(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is negative"))
    }
}

/// A share from 0 up to, not including, 1 (a margin of an error).
pub fn share_below_one(s: &str) -> Result<f64, String> {
    let v = non_negative_f64(s)?;
    if v < 1.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not below 1"))
    }
}

/// [`non_negative_f64`] as f32.
pub fn non_negative_f32(s: &str) -> Result<f32, String> {
    non_negative_f64(s).and_then(to_f32)
}

/// An integer within `range`, as a clap parser.
pub fn int_in(
    range: RangeInclusive<u64>,
) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v = whole(s)?;
        if !range.contains(&v) {
            return Err(format!(
                "{v} is outside {} to {}",
                range.start(),
                range.end()
            ));
        }
        usize::try_from(v).map_err(|_| format!("{v} is too large"))
    }
}

/// A `u64` of at least `min`.
pub fn u64_at_least(
    min: u64,
) -> impl Fn(&str) -> Result<u64, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v = whole(s)?;
        if v < min {
            return Err(format!("{v} is less than {min}"));
        }
        Ok(v)
    }
}

fn whole(s: &str) -> Result<u64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a whole number"))
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number"))
    }
}

fn to_f32(v: f64) -> Result<f32, String> {
    let f = v as f32;
    if f.is_finite() {
        Ok(f)
    } else {
        Err(format!("{v} is beyond single precision"))
    }
}

/// A shard `I/N`: piece I (0-based, as Slurm's SLURM_ARRAY_TASK_ID and a Kubernetes indexed
/// Job's JOB_COMPLETION_INDEX count) of N.
pub fn shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("'{s}' is not I/N (piece I of N, counted from 0)"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("'{v}' in '{s}' is not a whole number"))
    };
    let (i, n) = (num(i)?, num(n)?);
    if n == 0 || i >= n {
        return Err(format!(
            "'{s}': piece I of N counts from 0 to N-1, with N at least 1"
        ));
    }
    Ok((i, n))
}

/// `X,Y`: two numbers.
pub fn point(s: &str) -> Result<(f64, f64), String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("'{s}' is not X,Y"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("'{v}' in '{s}' is not a number"))
    };
    Ok((num(x)?, num(y)?))
}

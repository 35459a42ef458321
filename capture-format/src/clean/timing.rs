//! Time units and frame intervals: unit inference, medians, gaps and the
//! segments between them.

use std::ops::{Range, RangeInclusive};

/// Plausible median frame interval of a capture, seconds (240 Hz to 0.5 Hz).
pub const PLAUSIBLE_DT_S: RangeInclusive<f64> = (1.0 / 240.0)..=2.0;

/// An interval longer than this many median intervals is a gap.
pub const GAP_FACTOR: f64 = 1.5;

/// An interval longer than this (seconds) is a gap whatever the median:
/// with few frames the median is the gap itself. Above the sparsest
/// plausible rate ([`PLAUSIBLE_DT_S`]) so that keyframe logs stay whole.
pub const MAX_FRAME_INTERVAL_S: f64 = 5.0;

/// The unit of a source's timestamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimeUnit {
    /// Seconds.
    Seconds,
    /// Milliseconds.
    Milliseconds,
    /// Microseconds.
    Microseconds,
    /// Nanoseconds.
    Nanoseconds,
}

impl TimeUnit {
    /// All units, largest first.
    pub const ALL: [TimeUnit; 4] = [
        TimeUnit::Seconds,
        TimeUnit::Milliseconds,
        TimeUnit::Microseconds,
        TimeUnit::Nanoseconds,
    ];

    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::Seconds => 1.0,
            TimeUnit::Milliseconds => 1e-3,
            TimeUnit::Microseconds => 1e-6,
            TimeUnit::Nanoseconds => 1e-9,
        }
    }

    /// The short name used in files: `s`, `ms`, `us`, `ns`.
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::Seconds => "s",
            TimeUnit::Milliseconds => "ms",
            TimeUnit::Microseconds => "us",
            TimeUnit::Nanoseconds => "ns",
        }
    }

    /// Parses `s`, `ms`, `us` (or `µs`), `ns`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "s" => Some(TimeUnit::Seconds),
            "ms" => Some(TimeUnit::Milliseconds),
            "us" | "µs" => Some(TimeUnit::Microseconds),
            "ns" => Some(TimeUnit::Nanoseconds),
            _ => None,
        }
    }
}

/// A time gap in a cleaned track (never interpolated across).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// Time of the last frame before the gap, seconds from the first frame.
    pub after_time_s: f64,
    /// Length of the interval, seconds.
    pub duration_s: f64,
}

/// The median of a list (NaN-free), `None` when empty.
pub fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    Some(if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    })
}

/// Median of the positive intervals between sorted copies of `times`.
pub fn median_interval(times: &[f64]) -> Option<f64> {
    let mut sorted: Vec<f64> = times.iter().copied().filter(|t| t.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let mut dts: Vec<f64> = sorted
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|dt| *dt > 0.0)
        .collect();
    median(&mut dts)
}

/// The unit that puts the median interval of `raw_times` in
/// [`PLAUSIBLE_DT_S`]. The units are 1000× apart and the range spans 480×,
/// so at most one fits; `None` when none does.
pub fn detect_time_unit(raw_times: &[f64]) -> Option<TimeUnit> {
    let dt = median_interval(raw_times)?;
    TimeUnit::ALL
        .into_iter()
        .find(|unit| PLAUSIBLE_DT_S.contains(&(dt * unit.seconds())))
}

/// Splits sorted frame times at gaps longer than [`GAP_FACTOR`] × the median
/// interval or than [`MAX_FRAME_INTERVAL_S`]. Returns the segments (frame index ranges), the gaps and the
/// median interval.
pub fn split_at_gaps(times_s: &[f64]) -> (Vec<Range<usize>>, Vec<Gap>, Option<f64>) {
    let mut dts: Vec<f64> = times_s.windows(2).map(|w| w[1] - w[0]).collect();
    let Some(median_dt) = median(&mut dts) else {
        // Zero or one frame: no interval, at most one segment.
        let segments = std::iter::once(0..times_s.len())
            .filter(|r| !r.is_empty())
            .collect();
        return (segments, Vec::new(), None);
    };
    let mut segments = Vec::new();
    let mut gaps = Vec::new();
    let mut start = 0;
    for i in 1..times_s.len() {
        let dt = times_s[i] - times_s[i - 1];
        if dt > GAP_FACTOR * median_dt || dt > MAX_FRAME_INTERVAL_S {
            segments.push(start..i);
            gaps.push(Gap {
                after_time_s: times_s[i - 1],
                duration_s: dt,
            });
            start = i;
        }
    }
    segments.push(start..times_s.len());
    (segments, gaps, Some(median_dt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_split_segments() {
        let times = [0.0, 0.1, 0.2, 0.5, 0.6, 0.7];
        let (segments, gaps, median) = split_at_gaps(&times);
        assert_eq!(segments, vec![0..3, 3..6]);
        assert_eq!(gaps.len(), 1);
        assert!((gaps[0].after_time_s - 0.2).abs() < 1e-12);
        assert!((gaps[0].duration_s - 0.3).abs() < 1e-12);
        assert!((median.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(split_at_gaps(&[1.0]).0, vec![0..1]);
        // Two frames ten minutes apart: the median is the gap itself.
        let (segments, gaps, _) = split_at_gaps(&[0.0, 599.0]);
        assert_eq!(segments, vec![0..1, 1..2]);
        assert_eq!(gaps.len(), 1);
        assert!(split_at_gaps(&[]).0.is_empty());
    }
}

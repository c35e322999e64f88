//! Euro NCAP scoring of car-to-pedestrian tests, as the 2026 rating does (Crash Avoidance –
//! Frontal Collisions protocol v1.1): each grid cell (ego speed × impact position) gets a colour
//! band from the relative impact speed, each band a number of points, and a family's score is the
//! sum of its cell points × its available points ÷ its number of cells.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A grid cell's colour, worst first.
#[derive(
    Clone, Copy, Debug, Deserialize, Serialize, JsonSchema, PartialEq, Eq, PartialOrd, Ord, Hash,
)]
#[serde(rename_all = "snake_case")]
pub enum Band {
    /// Impact well above the band limits: 0 points.
    Red,
    /// 0.25 points.
    Brown,
    /// 0.5 points.
    Orange,
    /// 0.75 points.
    Yellow,
    /// No contact: 1 point.
    Green,
}

impl Band {
    /// Points of a cell in this band.
    pub fn points(self) -> f64 {
        match self {
            Band::Green => 1.0,
            Band::Yellow => 0.75,
            Band::Orange => 0.5,
            Band::Brown => 0.25,
            Band::Red => 0.0,
        }
    }

    /// One letter for grids in text (G, Y, O, B, R).
    pub fn letter(self) -> char {
        match self {
            Band::Green => 'G',
            Band::Yellow => 'Y',
            Band::Orange => 'O',
            Band::Brown => 'B',
            Band::Red => 'R',
        }
    }
}

/// The band of a test at `test_speed_kmh` with relative impact speed `impact_kmh` (0: no
/// contact); `turning` tests are green only without contact. Test speeds between the protocol's
/// 10 km/h steps (the 2023 grids' 5 km/h steps) take the band rule of the step below.
pub fn band(test_speed_kmh: f64, impact_kmh: f64, turning: bool) -> Band {
    if impact_kmh <= 0.0 {
        return Band::Green;
    }
    if turning || test_speed_kmh < 30.0 - 1e-9 {
        return Band::Red;
    }
    let limits: &[(f64, Band)] = if test_speed_kmh < 40.0 - 1e-9 {
        &[(10.0, Band::Brown)]
    } else if test_speed_kmh < 50.0 - 1e-9 {
        &[(10.0, Band::Orange), (20.0, Band::Brown)]
    } else {
        &[
            (10.0, Band::Yellow),
            (20.0, Band::Orange),
            (30.0, Band::Brown),
        ]
    };
    limits
        .iter()
        .find(|(v, _)| impact_kmh <= *v + 1e-9)
        .map_or(Band::Red, |(_, b)| *b)
}

/// A family's score: sum of cell points × `available` ÷ number of cells.
pub fn score(bands: &[Band], available: f64) -> f64 {
    if bands.is_empty() {
        return 0.0;
    }
    bands.iter().map(|b| b.points()).sum::<f64>() * available / bands.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_follow_the_2026_rating() {
        assert_eq!(band(10.0, 0.0, false), Band::Green);
        assert_eq!(band(20.0, 1.0, false), Band::Red);
        assert_eq!(band(30.0, 10.0, false), Band::Brown);
        assert_eq!(band(30.0, 10.5, false), Band::Red);
        assert_eq!(band(40.0, 5.0, false), Band::Orange);
        assert_eq!(band(40.0, 20.0, false), Band::Brown);
        assert_eq!(band(40.0, 21.0, false), Band::Red);
        assert_eq!(band(50.0, 10.0, false), Band::Yellow);
        assert_eq!(band(60.0, 15.0, false), Band::Orange);
        assert_eq!(band(60.0, 30.0, false), Band::Brown);
        assert_eq!(band(60.0, 31.0, false), Band::Red);
        assert_eq!(band(20.0, 0.0, true), Band::Green);
        assert_eq!(band(60.0, 1.0, true), Band::Red);
        assert_eq!(band(35.0, 5.0, false), Band::Brown);
        let s = score(&[Band::Green, Band::Yellow, Band::Red, Band::Orange], 2.0);
        assert!((s - 2.25 * 2.0 / 4.0).abs() < 1e-12);
    }
}

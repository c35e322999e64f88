//! Positions in a scenario file: a world point `[x, y]`, or map-relative — on a lane
//! (`{ lane = ID, s = M, offset = M }`) or on a crossing (`{ crosswalk = ID, side = "near",
//! offset = M }`) — so one scenario text works on any map with those ids.

use std::fmt;

use schemars::JsonSchema;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeMap, Serializer};
use serde::{Deserialize, Serialize};

/// A crossing's kerb side, seen from the ego: `near` is the end on the ego's right (the
/// nearside of right-hand traffic), `far` the end on its left.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The end on the ego's right.
    Near,
    /// The end on the ego's left.
    Far,
}

/// A position as written in a scenario file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Position {
    /// A world point (m).
    Point([f64; 2]),
    /// On a lane: arc length `s_m` along its centre line, `offset_m` to its left (m).
    Lane {
        /// Lane id.
        lane: i64,
        /// Arc length along the centre line (m).
        s_m: f64,
        /// Lateral offset, left positive (m).
        offset_m: f64,
    },
    /// On a crossing: `offset_m` along its centre line from the kerb end on `side` (negative:
    /// back from the kerb, off the crossing).
    Crosswalk {
        /// Crosswalk id.
        crosswalk: i64,
        /// Which end.
        side: Side,
        /// Distance along the centre line from that end (m).
        offset_m: f64,
    },
}

impl Position {
    /// Whether every number is finite and within `limit` in magnitude.
    pub fn is_finite_within(&self, limit: f64) -> bool {
        let ok = |v: f64| v.is_finite() && v.abs() <= limit;
        match *self {
            Position::Point([x, y]) => ok(x) && ok(y),
            Position::Lane { s_m, offset_m, .. } => ok(s_m) && ok(offset_m),
            Position::Crosswalk { offset_m, .. } => ok(offset_m),
        }
    }
}

/// The table form of a map-relative position.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapRef {
    lane: Option<i64>,
    s: Option<f64>,
    crosswalk: Option<i64>,
    side: Option<Side>,
    #[serde(default)]
    offset: f64,
}

impl MapRef {
    fn into_position(self) -> Result<Position, String> {
        match (self.lane, self.s, self.crosswalk, self.side) {
            (Some(lane), Some(s_m), None, None) => Ok(Position::Lane {
                lane,
                s_m,
                offset_m: self.offset,
            }),
            (None, None, Some(crosswalk), Some(side)) => Ok(Position::Crosswalk {
                crosswalk,
                side,
                offset_m: self.offset,
            }),
            _ => Err(
                "a map position is { lane = ID, s = M, offset = M } or { crosswalk = ID, side = \"near\" | \"far\", offset = M }"
                    .into(),
            ),
        }
    }
}

impl JsonSchema for Position {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Position".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "A world point [x, y] (m), a lane position { lane, s, offset } or a crossing position { crosswalk, side, offset }",
            "oneOf": [
                { "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2 },
                {
                    "type": "object",
                    "properties": {
                        "lane": { "type": "integer" },
                        "s": { "type": "number", "description": "arc length along the lane (m)" },
                        "offset": { "type": "number", "description": "to the lane's left (m)" }
                    },
                    "required": ["lane", "s"],
                    "additionalProperties": false
                },
                {
                    "type": "object",
                    "properties": {
                        "crosswalk": { "type": "integer" },
                        "side": { "enum": ["near", "far"] },
                        "offset": { "type": "number", "description": "along the crossing from that kerb end (m)" }
                    },
                    "required": ["crosswalk", "side"],
                    "additionalProperties": false
                }
            ]
        })
    }
}

impl Serialize for Position {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Position::Point(p) => p.serialize(s),
            Position::Lane {
                lane,
                s_m,
                offset_m,
            } => {
                let mut m = s.serialize_map(Some(3))?;
                m.serialize_entry("lane", &lane)?;
                m.serialize_entry("s", &s_m)?;
                m.serialize_entry("offset", &offset_m)?;
                m.end()
            }
            Position::Crosswalk {
                crosswalk,
                side,
                offset_m,
            } => {
                let mut m = s.serialize_map(Some(3))?;
                m.serialize_entry("crosswalk", &crosswalk)?;
                m.serialize_entry("side", &side)?;
                m.serialize_entry("offset", &offset_m)?;
                m.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for Position {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct PositionVisitor;
        impl<'de> Visitor<'de> for PositionVisitor {
            type Value = Position;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a point [x, y] or a map position { lane, s } / { crosswalk, side }")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Position, A::Error> {
                let p = Vec::<f64>::deserialize(de::value::SeqAccessDeserializer::new(seq))?;
                match p[..] {
                    [x, y] => Ok(Position::Point([x, y])),
                    _ => Err(de::Error::invalid_length(p.len(), &"a point [x, y]")),
                }
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Position, A::Error> {
                let r = MapRef::deserialize(de::value::MapAccessDeserializer::new(map))?;
                r.into_position().map_err(de::Error::custom)
            }
        }
        d.deserialize_any(PositionVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct Doc {
        p: Vec<Position>,
    }

    #[test]
    fn points_and_map_positions_parse() {
        let d: Doc = toml::from_str(
            "p = [[1, 2.5], { lane = 1000, s = 20 }, { crosswalk = 1, side = \"far\", offset = -1 }]",
        )
        .expect("parses");
        assert_eq!(d.p[0], Position::Point([1.0, 2.5]));
        assert_eq!(
            d.p[1],
            Position::Lane {
                lane: 1000,
                s_m: 20.0,
                offset_m: 0.0
            }
        );
        assert_eq!(
            d.p[2],
            Position::Crosswalk {
                crosswalk: 1,
                side: Side::Far,
                offset_m: -1.0
            }
        );
        for bad in [
            "p = [{ lane = 1 }]",
            "p = [{ lane = 1, s = 2, side = \"near\" }]",
            "p = [{ lan = 1, s = 2 }]",
            "p = [[1, 2, 3]]",
        ] {
            assert!(toml::from_str::<Doc>(bad).is_err(), "{bad}");
        }
    }
}

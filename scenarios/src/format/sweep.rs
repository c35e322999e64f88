//! Sweeps: `[sweep]` maps dotted field paths of the scenario (`"ego.speed_kmh"`,
//! `"pedestrian.0.start.impact_pct"`) to a list of values or a range (`"10..60 step 5"` or
//! `{ from = 10, to = 60, step = 5 }`, both ends included); the variants are the Cartesian
//! product, in the order the keys are written.

use toml::{Table, Value};

/// One swept field and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted field path.
    pub key: String,
    /// Values, in order.
    pub values: Vec<Value>,
}

/// The values of a range `from..to step` (both ends included, integers stay integers).
fn range(key: &str, from: &Value, to: &Value, step: &Value) -> Result<Vec<Value>, String> {
    let bad = || format!("sweep.{key}: a range needs numbers from, to and a step > 0");
    let num = |v: &Value| match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        _ => None,
    };
    let (a, b, s) = (
        num(from).ok_or_else(bad)?,
        num(to).ok_or_else(bad)?,
        num(step).ok_or_else(bad)?,
    );
    if !(a.is_finite() && b.is_finite() && s.is_finite() && s > 0.0 && b >= a) {
        return Err(bad());
    }
    let n = ((b - a) / s + 1e-9).floor() as u64 + 1;
    if n > super::MAX_VARIANTS as u64 {
        return Err(format!(
            "sweep.{key}: {n} values is over the limit of {} variants",
            super::MAX_VARIANTS
        ));
    }
    let ints = [from, to, step].iter().all(|v| v.is_integer());
    Ok((0..n)
        .map(|k| {
            if ints {
                Value::Integer(a as i64 + k as i64 * s as i64)
            } else {
                Value::Float(a + k as f64 * s)
            }
        })
        .collect())
}

/// Parses `"A..B step S"` (or `"A..B"`, step 1).
fn range_text(key: &str, text: &str) -> Result<Vec<Value>, String> {
    let bad = || format!("sweep.{key}: `{text}` is not a range `A..B step S`");
    let (span, step) = match text.split_once("step") {
        Some((span, step)) => (span.trim(), step.trim()),
        None => (text.trim(), "1"),
    };
    let (a, b) = span.split_once("..").ok_or_else(bad)?;
    let num = |s: &str| -> Result<Value, String> {
        let s = s.trim();
        s.parse::<i64>()
            .map(Value::Integer)
            .or_else(|_| s.parse::<f64>().map(Value::Float))
            .map_err(|_| bad())
    };
    range(key, &num(a)?, &num(b)?, &num(step)?)
}

/// The axes of a `[sweep]` table; an error names the key it is about.
pub fn axes(sweep: &Table) -> Result<Vec<Axis>, (String, String)> {
    sweep
        .iter()
        .map(|(key, v)| {
            axis_values(key, v)
                .map(|values| Axis {
                    key: key.clone(),
                    values,
                })
                .map_err(|m| (key.clone(), m))
        })
        .collect()
}

fn axis_values(key: &str, v: &Value) -> Result<Vec<Value>, String> {
    Ok(match v {
        Value::Array(items) if !items.is_empty() => items.clone(),
        Value::String(s) => range_text(key, s)?,
        Value::Table(t) => {
            let allowed = ["from", "to", "step"];
            if let Some(k) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
                return Err(format!(
                    "sweep.{key}: unknown key `{k}` (a range has from, to, step)"
                ));
            }
            match (t.get("from"), t.get("to"), t.get("step")) {
                (Some(a), Some(b), Some(s)) => range(key, a, b, s)?,
                _ => return Err(format!("sweep.{key}: a range needs from, to and step")),
            }
        }
        _ => {
            return Err(format!(
                "sweep.{key}: give a non-empty list of values or a range"
            ));
        }
    })
}

/// Every combination of one value per axis, first axis slowest.
pub fn combinations(axes: &[Axis]) -> Result<Vec<Vec<(String, Value)>>, String> {
    let total = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
        .filter(|n| *n <= super::MAX_VARIANTS)
        .ok_or_else(|| {
            format!(
                "the sweep is over the limit of {} variants",
                super::MAX_VARIANTS
            )
        })?;
    let mut out = Vec::with_capacity(total);
    for mut k in 0..total {
        let mut combo = vec![(String::new(), Value::Boolean(false)); axes.len()];
        for (i, a) in axes.iter().enumerate().rev() {
            combo[i] = (a.key.clone(), a.values[k % a.values.len()].clone());
            k /= a.values.len();
        }
        out.push(combo);
    }
    Ok(out)
}

/// Sets the dotted `key` of `table` to `value`. A missing table on the way is created (so an
/// optional section such as `perception` can be swept); a missing array entry is an error.
pub fn set(table: &mut Table, key: &str, value: Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let Some((last, path)) = parts.split_last() else {
        return Err("empty sweep key".into());
    };
    let missing = |at: &str| format!("sweep.\"{key}\": the scenario has no `{at}`");
    // The part after `i` (or the last) names an array entry: the table there cannot be made up.
    let indexes_next = |i: usize| parts.get(i + 1).is_some_and(|p| p.parse::<usize>().is_ok());
    let Some((first, inner)) = path.split_first() else {
        table.insert((*last).to_string(), value);
        return Ok(());
    };
    if !table.contains_key(*first) && !indexes_next(0) {
        table.insert((*first).to_string(), Value::Table(Table::new()));
    }
    let mut here: &mut Value = table.get_mut(*first).ok_or_else(|| missing(first))?;
    for (i, part) in inner.iter().enumerate() {
        here = match here {
            Value::Table(t) => {
                if !t.contains_key(*part) && !indexes_next(i + 1) {
                    t.insert((*part).to_string(), Value::Table(Table::new()));
                }
                t.get_mut(*part).ok_or_else(|| missing(part))?
            }
            Value::Array(a) => part
                .parse::<usize>()
                .ok()
                .and_then(|i| a.get_mut(i))
                .ok_or_else(|| missing(part))?,
            _ => return Err(missing(part)),
        };
    }
    match here {
        Value::Table(t) => {
            t.insert((*last).to_string(), value);
            Ok(())
        }
        Value::Array(a) => {
            let slot = last
                .parse::<usize>()
                .ok()
                .and_then(|i| a.get_mut(i))
                .ok_or_else(|| missing(last))?;
            *slot = value;
            Ok(())
        }
        _ => Err(missing(last)),
    }
}

/// A command-line value written in TOML (`0.2`, `[25, 75]`, `"x"`), if it is one.
pub fn parse_value(text: &str) -> Option<Value> {
    toml::from_str::<Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
}

/// The short name of a swept value in a variant name: the last part of its key.
pub fn label(combo: &[(String, Value)]) -> String {
    let short = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let unique = |k: &str| combo.iter().filter(|(o, _)| short(o) == short(k)).count() == 1;
    combo
        .iter()
        .map(|(k, v)| {
            let name = if unique(k) { short(k) } else { k.clone() };
            let v = match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            format!("{name}={v}")
        })
        .collect::<Vec<_>>()
        .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_lists_and_products() {
        let t: Table = toml::from_str(
            "\"ego.speed_kmh\" = \"10..60 step 10\"\nimpact = [25, 50, 75]\nx = { from = 0.5, to = 1.0, step = 0.25 }",
        )
        .expect("toml");
        let a = axes(&t).expect("axes");
        assert_eq!(a[0].values.len(), 6);
        assert_eq!(a[0].values[5], Value::Integer(60));
        assert_eq!(
            a[2].values,
            vec![Value::Float(0.5), Value::Float(0.75), Value::Float(1.0)]
        );
        let c = combinations(&a).expect("combos");
        assert_eq!(c.len(), 6 * 3 * 3);
        assert_eq!(label(&c[1]), "speed_kmh=10,impact=25,x=0.75");
        for bad in [
            "a = []",
            "a = \"5..1\"",
            "a = \"1..5 step 0\"",
            "a = { from = 1, to = 2 }",
            "a = 3",
        ] {
            let t: Table = toml::from_str(bad).expect("toml");
            assert!(axes(&t).is_err(), "{bad}");
        }
    }

    #[test]
    fn set_walks_tables_and_arrays() {
        let mut t: Table = toml::from_str(
            "[ego]\nspeed_kmh = 1\n[[pedestrian]]\n[pedestrian.start]\nwhen = \"sync\"\n",
        )
        .expect("toml");
        set(&mut t, "ego.speed_kmh", Value::Integer(40)).expect("set");
        set(&mut t, "pedestrian.0.start.impact_pct", Value::Integer(25)).expect("set");
        assert_eq!(t["ego"]["speed_kmh"], Value::Integer(40));
        assert_eq!(
            t["pedestrian"][0]["start"]["impact_pct"],
            Value::Integer(25)
        );
        assert!(set(&mut t, "vehicle.0.speed_kmh", Value::Integer(1)).is_err());
        assert!(set(&mut t, "pedestrian.3.speed_kmh", Value::Integer(1)).is_err());
        set(&mut t, "perception.noise_m", Value::Float(0.2)).expect("a new section");
        assert_eq!(t["perception"]["noise_m"], Value::Float(0.2));
    }
}

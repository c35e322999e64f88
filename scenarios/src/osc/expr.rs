//! OpenSCENARIO parameters: `$name` references and `${…}` expressions (+ − * / %, unary minus,
//! parentheses, `round floor ceil sqrt pow`, and `pi` as the NCAP catalogs use it), evaluated in
//! a scope of declared and assigned parameters.

/// Parameters in declaration order; a later declaration or assignment of a name wins.
#[derive(Clone, Debug, Default)]
pub struct Scope {
    values: Vec<(String, String)>,
}

impl Scope {
    /// Sets `name` to the already resolved `value`.
    pub fn set(&mut self, name: &str, value: String) {
        match self.values.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = value,
            None => self.values.push((name.to_string(), value)),
        }
    }

    /// The value of `name`.
    pub fn get(&self, name: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    /// Every parameter and its value, in declaration order.
    pub fn pairs(&self) -> impl Iterator<Item = (&str, &str)> {
        self.values.iter().map(|(n, v)| (n.as_str(), v.as_str()))
    }

    /// Whether `name` is declared.
    pub fn has(&self, name: &str) -> bool {
        self.get(name).is_some()
    }

    /// Resolves attribute text: `${expr}` is evaluated, `$name` looked up, anything else is
    /// literal.
    pub fn resolve(&self, text: &str) -> Result<String, String> {
        let t = text.trim();
        if let Some(inner) = t.strip_prefix("${").and_then(|r| r.strip_suffix('}')) {
            let v = Parser::new(inner, self).expression()?;
            Ok(number_text(v))
        } else if let Some(name) = t.strip_prefix('$') {
            self.get(name)
                .map(str::to_string)
                .ok_or_else(|| format!("parameter `${name}` is not declared"))
        } else {
            Ok(text.to_string())
        }
    }
}

/// A number as parameter text (shortest form that reads back to the same value).
pub fn number_text(v: f64) -> String {
    format!("{v}")
}

struct Parser<'a> {
    text: &'a str,
    pos: usize,
    scope: &'a Scope,
}

impl<'a> Parser<'a> {
    fn new(text: &'a str, scope: &'a Scope) -> Self {
        Self {
            text,
            pos: 0,
            scope,
        }
    }

    fn expression(mut self) -> Result<f64, String> {
        let v = self.sum()?;
        self.skip_space();
        if self.pos < self.text.len() {
            return Err(format!(
                "in `${{{}}}`: unexpected `{}`",
                self.text,
                &self.text[self.pos..]
            ));
        }
        if !v.is_finite() {
            return Err(format!("`${{{}}}` is not a finite number", self.text));
        }
        Ok(v)
    }

    fn skip_space(&mut self) {
        while self.text[self.pos..].starts_with(char::is_whitespace) {
            self.pos += 1;
        }
    }

    fn eat(&mut self, c: char) -> bool {
        self.skip_space();
        if self.text[self.pos..].starts_with(c) {
            self.pos += c.len_utf8();
            true
        } else {
            false
        }
    }

    fn sum(&mut self) -> Result<f64, String> {
        let mut v = self.product()?;
        loop {
            if self.eat('+') {
                v += self.product()?;
            } else if self.eat('-') {
                v -= self.product()?;
            } else {
                return Ok(v);
            }
        }
    }

    fn product(&mut self) -> Result<f64, String> {
        let mut v = self.unary()?;
        loop {
            let op = if self.eat('*') {
                '*'
            } else if self.eat('/') {
                '/'
            } else if self.eat('%') {
                '%'
            } else {
                return Ok(v);
            };
            let r = self.unary()?;
            if op != '*' && r == 0.0 {
                return Err(format!("in `${{{}}}`: division by zero", self.text));
            }
            v = match op {
                '*' => v * r,
                '/' => v / r,
                _ => v % r,
            };
        }
    }

    fn unary(&mut self) -> Result<f64, String> {
        if self.eat('-') {
            return Ok(-self.unary()?);
        }
        self.atom()
    }

    fn atom(&mut self) -> Result<f64, String> {
        self.skip_space();
        let rest = &self.text[self.pos..];
        if self.eat('(') {
            let v = self.sum()?;
            return if self.eat(')') {
                Ok(v)
            } else {
                Err(format!("in `${{{}}}`: missing `)`", self.text))
            };
        }
        if let Some(name) = rest.strip_prefix('$') {
            let len = ident_len(name);
            let name = &name[..len];
            self.pos += 1 + len;
            let value = self.scope.get(name).ok_or_else(|| {
                format!(
                    "in `${{{}}}`: parameter `${name}` is not declared",
                    self.text
                )
            })?;
            return value.trim().parse().map_err(|_| {
                format!(
                    "in `${{{}}}`: parameter `${name}` = \"{value}\" is not a number",
                    self.text
                )
            });
        }
        let num_len = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E'))
            .unwrap_or(rest.len());
        if num_len > 0 && rest.starts_with(|c: char| c.is_ascii_digit() || c == '.') {
            // An exponent's sign belongs to the number.
            let mut len = num_len;
            let bytes = rest.as_bytes();
            if len < rest.len()
                && matches!(bytes[len - 1], b'e' | b'E')
                && matches!(bytes[len], b'+' | b'-')
            {
                len += 1 + rest[len + 1..]
                    .find(|c: char| !c.is_ascii_digit())
                    .unwrap_or(rest.len() - len - 1);
            }
            self.pos += len;
            return rest[..len].parse().map_err(|_| {
                format!(
                    "in `${{{}}}`: `{}` is not a number",
                    self.text,
                    &rest[..len]
                )
            });
        }
        let len = ident_len(rest);
        if len == 0 {
            return Err(format!(
                "in `${{{}}}`: expected a number, `$name`, a function or `(` at `{rest}`",
                self.text
            ));
        }
        let name = &rest[..len];
        self.pos += len;
        if name == "pi" {
            return Ok(std::f64::consts::PI);
        }
        if !self.eat('(') {
            return Err(format!("in `${{{}}}`: unknown name `{name}`", self.text));
        }
        let a = self.sum()?;
        let b = if self.eat(',') {
            Some(self.sum()?)
        } else {
            None
        };
        if !self.eat(')') {
            return Err(format!(
                "in `${{{}}}`: missing `)` after {name}(…",
                self.text
            ));
        }
        match (name, b) {
            ("round", None) => Ok(a.round()),
            ("floor", None) => Ok(a.floor()),
            ("ceil", None) => Ok(a.ceil()),
            ("sqrt", None) if a >= 0.0 => Ok(a.sqrt()),
            ("sqrt", None) => Err(format!("in `${{{}}}`: sqrt of {a}", self.text)),
            ("pow", Some(b)) => Ok(a.powf(b)),
            _ => Err(format!(
                "in `${{{}}}`: unknown function `{name}`",
                self.text
            )),
        }
    }
}

fn ident_len(s: &str) -> usize {
    s.find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scope() -> Scope {
        let mut s = Scope::default();
        s.set("VRU_initS", "150".into());
        s.set("Ego_speed_kph", "30".into());
        s.set("name", "CPNA".into());
        s
    }

    #[test]
    fn expressions_follow_precedence_and_references() {
        let s = scope();
        let r = |t: &str| s.resolve(t).expect(t);
        assert_eq!(
            r("${0.6/2-0.36}").parse::<f64>().expect("n"),
            0.6 / 2.0 - 0.36
        );
        assert_eq!(
            r("${$VRU_initS-6*$Ego_speed_kph/3.6}"),
            number_text(150.0 - 6.0 * 30.0 / 3.6)
        );
        assert_eq!(r("${-1*(1+1.815/2)}"), number_text(-(1.0 + 1.815 / 2.0)));
        assert_eq!(r("${-$VRU_initS}"), "-150");
        assert_eq!(r("${1*pi/2}"), number_text(std::f64::consts::FRAC_PI_2));
        assert_eq!(r("${pow(2, 3) + sqrt(16) + round(0.6) + 7 % 4}"), "16");
        assert_eq!(r("${1e-3*2}"), "0.002");
        assert_eq!(r("${2.5e+1}"), "25");
        assert_eq!(r("$name"), "CPNA");
        assert_eq!(r("plain"), "plain");
    }

    #[test]
    fn bad_expressions_say_what_is_wrong() {
        let s = scope();
        let e = |t: &str| s.resolve(t).expect_err(t);
        assert!(e("${1/0}").contains("division by zero"));
        assert!(e("${$VRU_initS/($Ego_speed_kph-30)}").contains("division by zero"));
        assert!(e("$nope").contains("`$nope` is not declared"));
        assert!(e("${$nope+1}").contains("`$nope` is not declared"));
        assert!(e("${$name*2}").contains("is not a number"));
        assert!(e("${(1+2}").contains("missing `)`"));
        assert!(e("${1+}").contains("expected a number"));
        assert!(e("${foo(1)}").contains("unknown function `foo`"));
        assert!(e("${1 2}").contains("unexpected `2`"));
        assert!(e("${pow(10, 400)}").contains("not a finite number"));
    }
}

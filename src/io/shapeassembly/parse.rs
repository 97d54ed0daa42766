//! Parser of ShapeAssembly program text into blocks of statements.
//!
//! The grammar is line based: `Assembly <name> {` opens a block, `}` closes it and every line in
//! between is one statement. Only syntax is checked here; names, faces and axes are resolved
//! when the program is executed (see [`super::exec`]), so that the two kinds of problems are
//! reported apart.

use crate::error::{Error, Result};
use std::fmt;
use std::path::Path;

/// A whole program: `blocks[0]` is the root (the first block in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The blocks in file order; block names are unique.
    pub blocks: Vec<Block>,
}

/// One `Assembly <name> { ... }` block.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// The name in the header; a cuboid whose name contains `Program_` is refined by the block of
    /// that name.
    pub name: String,
    /// Line of the `Assembly` header (1-based).
    pub line: usize,
    /// The statements in file order.
    pub stmts: Vec<Stmt>,
}

/// A statement and the line it came from (1-based).
#[derive(Debug, Clone, PartialEq)]
pub struct Stmt {
    /// Line of the statement in the file (1-based).
    pub line: usize,
    /// The parsed statement.
    pub op: Op,
}

/// The five statements of the language.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    /// `name = Cuboid(l, h, w, aligned)`: a cuboid of lengths (x, y, z) = (l, h, w).
    Cuboid {
        /// The cuboid's variable name; `bbox` is the block's bounding box.
        name: String,
        /// Lengths (l, h, w) along the cuboid's own x, y and z axes.
        dims: [f64; 3],
        /// Whether it keeps the bbox's axes: later attachments grow it instead of rotating it.
        aligned: bool,
    },
    /// `attach(a, b, x1, y1, z1, x2, y2, z2)`: point `pa` of `a` (in its unit cube) meets point
    /// `pb` of `b`.
    Attach {
        /// The cuboid that is moved; `bbox` is refused when executed.
        a: String,
        /// The cuboid it is attached to.
        b: String,
        /// The point of `a`, in its unit-cube coordinates (0..=1 per axis).
        pa: [f64; 3],
        /// The point of `b`, in its unit-cube coordinates (0..=1 per axis).
        pb: [f64; 3],
    },
    /// `squeeze(a, b, c, face, u, v)`: `a` between `b` and `c`, at (u, v) on `face`.
    Squeeze {
        /// The cuboid that is squeezed.
        a: String,
        /// The cuboid that `face` of `a` meets.
        b: String,
        /// The cuboid that the opposite face of `a` meets.
        c: String,
        /// A face of `a`: `right`, `left`, `top`, `bot`, `front` or `back` (checked when executed).
        face: String,
        /// Unit-cube coordinate on `b` and `c` along the first axis that is not `face`'s normal.
        u: f64,
        /// Unit-cube coordinate on `b` and `c` along the second axis that is not `face`'s normal.
        v: f64,
    },
    /// `reflect(a, axis)`: a mirrored copy of `a` across the block's mid-plane.
    Reflect {
        /// The cuboid to copy; `bbox` is refused when executed.
        a: String,
        /// `X`, `Y` or `Z`: the bbox axis normal to the mirror plane (checked when executed).
        axis: String,
    },
    /// `translate(a, axis, n, d)`: `n` copies of `a` spread over `d` times the block's extent.
    Translate {
        /// The cuboid to copy; `bbox` is refused when executed.
        a: String,
        /// `X`, `Y` or `Z`: the bbox axis to copy along (checked when executed).
        axis: String,
        /// Number of copies; none are made when it is below 1.
        n: i64,
        /// Distance of the last copy from `a`, as a share of the bbox's extent along `axis`.
        d: f64,
    },
}

impl Program {
    /// Index in [`Program::blocks`] of the block called `name`.
    pub fn block(&self, name: &str) -> Option<usize> {
        self.blocks.iter().position(|b| b.name == name)
    }

    /// Number of statements in all blocks.
    pub fn statements(&self) -> usize {
        self.blocks.iter().map(|b| b.stmts.len()).sum()
    }
}

fn nums(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", ")
}

fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

impl fmt::Display for Op {
    /// The statement as ShapeAssembly text.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Op::Cuboid { name, dims, aligned } => {
                write!(f, "{name} = Cuboid({}, {})", nums(dims), py_bool(*aligned))
            }
            Op::Attach { a, b, pa, pb } => write!(f, "attach({a}, {b}, {}, {})", nums(pa), nums(pb)),
            Op::Squeeze { a, b, c, face, u, v } => {
                write!(f, "squeeze({a}, {b}, {c}, {face}, {u:?}, {v:?})")
            }
            Op::Reflect { a, axis } => write!(f, "reflect({a}, {axis})"),
            Op::Translate { a, axis, n, d } => write!(f, "translate({a}, {axis}, {n}, {d:?})"),
        }
    }
}

impl fmt::Display for Program {
    /// The program as ShapeAssembly text (parses back to the same program, lines aside).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in &self.blocks {
            writeln!(f, "Assembly {} {{", b.name)?;
            for s in &b.stmts {
                writeln!(f, "\t{}", s.op)?;
            }
            writeln!(f, "}}")?;
        }
        Ok(())
    }
}

/// A statement quoted in an error, shortened when it is very long.
pub(crate) fn quote(s: &str) -> String {
    const MAX: usize = 120;
    if s.chars().count() <= MAX {
        format!("`{s}`")
    } else {
        let head: String = s.chars().take(MAX).collect();
        format!("`{head}...`")
    }
}

/// Parses program text; `path` names the source in errors, which give the line and the statement.
pub fn parse_program(text: &str, path: &Path) -> Result<Program> {
    let err = |line: usize, stmt: &str, msg: String| {
        Error::parse(path, format!("line {line}"), format!("{msg} in {}", quote(stmt)))
    };
    let mut blocks: Vec<Block> = Vec::new();
    let mut open: Option<Block> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() {
            continue;
        }
        if let Some(rest) = s.strip_prefix("Assembly") {
            if let Some(b) = &open {
                return Err(err(
                    line,
                    s,
                    format!(
                        "a block starts inside block {} (opened on line {}; missing `}}`?)",
                        b.name, b.line
                    ),
                ));
            }
            let name = rest
                .strip_suffix('{')
                .map(str::trim)
                .filter(|n| rest.starts_with(char::is_whitespace) && is_ident(n))
                .ok_or_else(|| err(line, s, "expected `Assembly <name> {`".into()))?;
            if let Some(prev) = blocks.iter().find(|b| b.name == name) {
                return Err(err(
                    line,
                    s,
                    format!("block {name} is defined twice (first on line {})", prev.line),
                ));
            }
            open = Some(Block {
                name: name.to_string(),
                line,
                stmts: Vec::new(),
            });
        } else if s == "}" {
            match open.take() {
                Some(b) => blocks.push(b),
                None => return Err(err(line, s, "`}` without an open block".into())),
            }
        } else {
            let Some(b) = open.as_mut() else {
                return Err(err(line, s, "statement outside an `Assembly` block".into()));
            };
            let op = parse_op(s).map_err(|m| err(line, s, m))?;
            b.stmts.push(Stmt { line, op });
        }
    }
    if let Some(b) = open {
        return Err(Error::parse(
            path,
            format!("line {}", b.line),
            format!("block {} is not closed (the file ends before its `}}`)", b.name),
        ));
    }
    if blocks.is_empty() {
        return Err(Error::parse(path, "line 1", "no `Assembly` block in the file"));
    }
    Ok(Program { blocks })
}

/// Parses one statement (already trimmed).
pub fn parse_op(s: &str) -> std::result::Result<Op, String> {
    let open = s.find('(').ok_or_else(|| {
        "expected a statement: `name = Cuboid(...)`, `attach(...)`, `squeeze(...)`, `reflect(...)` or `translate(...)`"
            .to_string()
    })?;
    let inner = s[open + 1..]
        .strip_suffix(')')
        .ok_or("the statement must end with `)`")?;
    if inner.contains(['(', ')']) {
        return Err("unexpected parenthesis inside the argument list".into());
    }
    let head = s[..open].trim();
    let args: Vec<&str> = inner.split(',').map(str::trim).collect();
    let (func, target) = match head.split_once('=') {
        Some((name, func)) => (func.trim(), Some(name.trim())),
        None => (head, None),
    };
    let want = |n: &[usize]| -> std::result::Result<(), String> {
        if n.contains(&args.len()) {
            Ok(())
        } else {
            let n: Vec<String> = n.iter().map(|x| x.to_string()).collect();
            Err(format!(
                "{func} takes {} arguments, found {}",
                n.join(" or "),
                args.len()
            ))
        }
    };
    let ident = |k: usize| -> std::result::Result<String, String> {
        if is_ident(args[k]) {
            Ok(args[k].to_string())
        } else {
            Err(format!(
                "argument {} of {func}: `{}` is not a name",
                k + 1,
                args[k]
            ))
        }
    };
    let num = |k: usize| -> std::result::Result<f64, String> {
        match args[k].parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(format!(
                "argument {} of {func}: `{}` is not a finite number",
                k + 1,
                args[k]
            )),
            Err(_) => Err(format!(
                "argument {} of {func}: `{}` is not a number",
                k + 1,
                args[k]
            )),
        }
    };
    let nums3 =
        |k: usize| -> std::result::Result<[f64; 3], String> { Ok([num(k)?, num(k + 1)?, num(k + 2)?]) };
    match (func, target) {
        ("Cuboid", Some(name)) => {
            if !is_ident(name) {
                return Err(format!("`{name}` is not a cuboid name"));
            }
            want(&[3, 4])?;
            let aligned = match args.get(3) {
                None => false,
                Some(&"True") => true,
                Some(&"False") => false,
                Some(other) => return Err(format!("argument 4 of Cuboid: `{other}` is not True or False")),
            };
            Ok(Op::Cuboid {
                name: name.to_string(),
                dims: nums3(0)?,
                aligned,
            })
        }
        (_, Some(_)) => Err(format!("only `Cuboid(...)` can be assigned, found `{func}`")),
        ("attach", None) => {
            want(&[8])?;
            Ok(Op::Attach {
                a: ident(0)?,
                b: ident(1)?,
                pa: nums3(2)?,
                pb: nums3(5)?,
            })
        }
        ("squeeze", None) => {
            want(&[6])?;
            Ok(Op::Squeeze {
                a: ident(0)?,
                b: ident(1)?,
                c: ident(2)?,
                face: ident(3)?,
                u: num(4)?,
                v: num(5)?,
            })
        }
        ("reflect", None) => {
            want(&[2])?;
            Ok(Op::Reflect {
                a: ident(0)?,
                axis: ident(1)?,
            })
        }
        ("translate", None) => {
            want(&[4])?;
            let n = args[2]
                .parse::<i64>()
                .map_err(|_| format!("argument 3 of translate: `{}` is not a whole number", args[2]))?;
            Ok(Op::Translate {
                a: ident(0)?,
                axis: ident(1)?,
                n,
                d: num(3)?,
            })
        }
        (other, None) => Err(format!("unknown statement `{other}`")),
    }
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "Assembly Program_0 {\n\tbbox = Cuboid(0.7, 1.4, 0.8, True)\n\
        \tcube0 = Cuboid(0.1, 0.2, 0.3, False)\n\
        \tattach(cube0, bbox, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5)\n\
        \tsqueeze(cube0, bbox, bbox, top, 0.083, 0.08)\n\
        \treflect(cube0, X)\n\ttranslate(cube0, Z, 4, 0.757)\n}\n";

    fn p(text: &str) -> Result<Program> {
        parse_program(text, Path::new("t.txt"))
    }

    #[test]
    fn parses_every_statement() {
        let prog = p(SAMPLE).unwrap();
        assert_eq!(prog.blocks.len(), 1);
        let b = &prog.blocks[0];
        assert_eq!((b.name.as_str(), b.line, b.stmts.len()), ("Program_0", 1, 6));
        assert_eq!(
            b.stmts[1].op,
            Op::Cuboid {
                name: "cube0".into(),
                dims: [0.1, 0.2, 0.3],
                aligned: false
            }
        );
        assert_eq!(
            b.stmts[2].op,
            Op::Attach {
                a: "cube0".into(),
                b: "bbox".into(),
                pa: [0.5, 0.0, 0.5],
                pb: [0.5, 0.0, 0.5]
            }
        );
        assert_eq!(b.stmts[3].line, 5);
        assert!(matches!(&b.stmts[3].op, Op::Squeeze { face, u, .. } if face == "top" && *u == 0.083));
        assert!(matches!(&b.stmts[5].op, Op::Translate { n: 4, d, .. } if *d == 0.757));
        // Printing gives text that parses to the same program.
        let again = p(&prog.to_string()).unwrap();
        assert_eq!(
            again.blocks[0].stmts.iter().map(|s| &s.op).collect::<Vec<_>>(),
            b.stmts.iter().map(|s| &s.op).collect::<Vec<_>>()
        );
    }

    #[test]
    fn errors_name_line_and_statement() {
        let bad = SAMPLE.replace("0.083", "0.0x3");
        let e = p(&bad).unwrap_err().to_string();
        assert!(e.starts_with("t.txt: line 5:"), "{e}");
        assert!(e.contains("`0.0x3` is not a number"), "{e}");
        assert!(e.contains("squeeze(cube0"), "{e}");
        for (text, needle) in [
            (SAMPLE.replace("}\n", ""), "not closed"),
            (SAMPLE.replace("True)", "Yes)"), "not True or False"),
            (
                SAMPLE.replace("reflect(cube0, X)", "reflect(cube0)"),
                "takes 2 arguments",
            ),
            (SAMPLE.replace("reflect", "rotate"), "unknown statement"),
            (SAMPLE.replace("4, 0.757", "4.5, 0.757"), "whole number"),
            (SAMPLE.replace("0.757", "nan"), "finite"),
            (format!("{SAMPLE}{SAMPLE}"), "defined twice"),
            (format!("x\n{SAMPLE}"), "outside"),
            ("\n\n".to_string(), "no `Assembly`"),
            (SAMPLE.replace("X)", "X))"), "parenthesis"),
            (SAMPLE.replace("X)", "X"), "end with"),
        ] {
            let e = p(&text).unwrap_err().to_string();
            assert!(e.contains(needle), "{needle}: {e}");
        }
    }
}

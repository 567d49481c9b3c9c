//! CSG expressions over named fields (SPEC 2): parsing, interval bounds, per-cell
//! simplification and the flat programs that cells run, with their scalar interpreter here and
//! its 8-lane twin in [`lanes`].
//!
//! Union is min, intersection max, difference `a - b = max(a, -b)`, complement `-a`, evaluated
//! per sample on the interpolated fields so that CSG edges stay sharp at any resolution.
//!
//! Per cell, a field whose nodes are all positive (or all negative) there is replaced by its
//! sign and the expression is folded: `a | outside = a`, `a & outside = outside`, and so on.
//! Min, max and negation preserve the sign of the result under that replacement, so the
//! simplified expression has the same zero set and the same deciding field at every point of
//! the cell. What is left compiles to a postfix program of [`Op`]s over cell-local slots.

pub mod lanes;

use std::fmt;

/// Deepest evaluation stack a program may need; the parser refuses deeper expressions.
pub const MAX_STACK: usize = 32;

#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    Field(usize),
    Not(Box<Expr>),
    Union(Box<Expr>, Box<Expr>),
    Inter(Box<Expr>, Box<Expr>),
    Diff(Box<Expr>, Box<Expr>),
}

/// A parse error at a byte position of the expression.
#[derive(Debug, PartialEq)]
pub struct ParseError {
    pub at: usize,
    pub msg: String,
}

impl Expr {
    /// Parses `src` with field names `names`: `!` binds tightest, then `&` and `-` (left to
    /// right), then `|`.
    pub fn parse(src: &str, names: &[String]) -> Result<Expr, ParseError> {
        let mut p = Parser {
            src: src.as_bytes(),
            pos: 0,
            names,
            depth: 0,
        };
        let e = p.union()?;
        p.skip_ws();
        if p.pos < p.src.len() {
            return Err(p.err(format!("unexpected '{}'", p.src[p.pos] as char)));
        }
        if e.stack_depth() > MAX_STACK {
            return Err(ParseError {
                at: 0,
                msg: format!("expression nests deeper than {MAX_STACK} levels"),
            });
        }
        Ok(e)
    }

    /// The union of fields `0..n`, the default expression.
    pub fn union_of(n: usize) -> Expr {
        (1..n).fold(Expr::Field(0), |acc, i| {
            Expr::Union(Box::new(acc), Box::new(Expr::Field(i)))
        })
    }

    /// Stack slots the postfix form needs.
    pub fn stack_depth(&self) -> usize {
        match self {
            Expr::Field(_) => 1,
            Expr::Not(a) => a.stack_depth(),
            Expr::Union(a, b) | Expr::Inter(a, b) | Expr::Diff(a, b) => {
                a.stack_depth().max(1 + b.stack_depth())
            }
        }
    }

    /// The value at a point given every field's value there.
    pub fn eval(&self, v: &[f32]) -> f32 {
        match self {
            Expr::Field(i) => v[*i],
            Expr::Not(a) => -a.eval(v),
            Expr::Union(a, b) => a.eval(v).min(b.eval(v)),
            Expr::Inter(a, b) => a.eval(v).max(b.eval(v)),
            Expr::Diff(a, b) => a.eval(v).max(-b.eval(v)),
        }
    }

    /// Interval extension: bounds on the result from bounds on each field.
    pub fn interval(&self, b: &[(f32, f32)]) -> (f32, f32) {
        match self {
            Expr::Field(i) => b[*i],
            Expr::Not(a) => {
                let (lo, hi) = a.interval(b);
                (-hi, -lo)
            }
            Expr::Union(x, y) => {
                let (a, c) = (x.interval(b), y.interval(b));
                (a.0.min(c.0), a.1.min(c.1))
            }
            Expr::Inter(x, y) => {
                let (a, c) = (x.interval(b), y.interval(b));
                (a.0.max(c.0), a.1.max(c.1))
            }
            Expr::Diff(x, y) => {
                let (a, c) = (x.interval(b), y.interval(b));
                (a.0.max(-c.1), a.1.max(-c.0))
            }
        }
    }

    /// Replaces each field whose class is not [`Class::Mixed`] by its sign and folds constants.
    pub fn simplify(&self, class: &[Class]) -> Simplified {
        use Simplified::{Expr as E, Inside, Outside};
        match self {
            Expr::Field(i) => match class[*i] {
                Class::Inside => Inside,
                Class::Outside => Outside,
                Class::Mixed => E(Expr::Field(*i)),
            },
            Expr::Not(a) => match a.simplify(class) {
                Inside => Outside,
                Outside => Inside,
                E(Expr::Not(inner)) => E(*inner),
                E(e) => E(Expr::Not(Box::new(e))),
            },
            Expr::Union(a, b) => match (a.simplify(class), b.simplify(class)) {
                (Inside, _) | (_, Inside) => Inside,
                (Outside, x) | (x, Outside) => x,
                (E(x), E(y)) => E(Expr::Union(Box::new(x), Box::new(y))),
            },
            Expr::Inter(a, b) => match (a.simplify(class), b.simplify(class)) {
                (Outside, _) | (_, Outside) => Outside,
                (Inside, x) | (x, Inside) => x,
                (E(x), E(y)) => E(Expr::Inter(Box::new(x), Box::new(y))),
            },
            Expr::Diff(a, b) => match (a.simplify(class), b.simplify(class)) {
                (Outside, _) | (_, Inside) => Outside,
                (x, Outside) => x,
                (Inside, E(y)) => E(Expr::Not(Box::new(y))),
                (E(x), E(y)) => E(Expr::Diff(Box::new(x), Box::new(y))),
            },
        }
    }

    /// The fields the expression reads, in first-use order.
    pub fn fields(&self, out: &mut Vec<usize>) {
        match self {
            Expr::Field(i) => {
                if !out.contains(i) {
                    out.push(*i)
                }
            }
            Expr::Not(a) => a.fields(out),
            Expr::Union(a, b) | Expr::Inter(a, b) | Expr::Diff(a, b) => {
                a.fields(out);
                b.fields(out);
            }
        }
    }

    /// Postfix code with each field replaced by its slot in `slots` (from [`Expr::fields`]).
    pub fn compile(&self, slots: &[usize], out: &mut Vec<Op>) {
        match self {
            Expr::Field(i) => {
                let slot = slots
                    .iter()
                    .position(|s| s == i)
                    .expect("slots come from fields()");
                out.push(Op::load(slot));
            }
            Expr::Not(a) => {
                a.compile(slots, out);
                out.push(Op::NEG);
            }
            Expr::Union(a, b) => {
                a.compile(slots, out);
                b.compile(slots, out);
                out.push(Op::MIN);
            }
            Expr::Inter(a, b) => {
                a.compile(slots, out);
                b.compile(slots, out);
                out.push(Op::MAX);
            }
            Expr::Diff(a, b) => {
                a.compile(slots, out);
                b.compile(slots, out);
                out.push(Op::NEG);
                out.push(Op::MAX);
            }
        }
    }

    pub fn display<'a>(&'a self, names: &'a [String]) -> impl fmt::Display + 'a {
        ExprDisplay { e: self, names }
    }
}

struct ExprDisplay<'a> {
    e: &'a Expr,
    names: &'a [String],
}

impl fmt::Display for ExprDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sub = |e| ExprDisplay {
            e,
            names: self.names,
        };
        match self.e {
            Expr::Field(i) => write!(f, "{}", self.names[*i]),
            Expr::Not(a) => write!(f, "!{}", sub(a)),
            Expr::Union(a, b) => write!(f, "({} | {})", sub(a), sub(b)),
            Expr::Inter(a, b) => write!(f, "({} & {})", sub(a), sub(b)),
            Expr::Diff(a, b) => write!(f, "({} - {})", sub(a), sub(b)),
        }
    }
}

/// What the node values of one field in one cell say about its sign there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// All nodes negative: the trilinear field is negative everywhere in the cell.
    Inside,
    /// All nodes positive.
    Outside,
    Mixed,
}

impl Class {
    pub fn of(lo: f32, hi: f32) -> Class {
        if hi < 0.0 {
            Class::Inside
        } else if lo > 0.0 {
            Class::Outside
        } else {
            Class::Mixed
        }
    }
}

/// An expression after per-cell simplification.
#[derive(Clone, Debug, PartialEq)]
pub enum Simplified {
    Inside,
    Outside,
    Expr(Expr),
}

/// One instruction of a cell program, a byte: a slot load, or min / max / negate on the stack.
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(transparent)]
pub struct Op(pub u8);

impl Op {
    pub const MIN: Op = Op(0xFD);
    pub const MAX: Op = Op(0xFE);
    pub const NEG: Op = Op(0xFF);
    /// Slots a cell may have.
    pub const MAX_SLOTS: usize = 0xFD;

    pub fn load(slot: usize) -> Op {
        assert!(
            slot < Self::MAX_SLOTS,
            "slot count is checked when the scene is read"
        );
        Op(slot as u8)
    }

    #[inline]
    pub fn slot(self) -> Option<usize> {
        (self.0 < 0xFD).then_some(self.0 as usize)
    }
}

/// Runs a program on scalar slot values. Returns the value and the deciding slot with its sign
/// (`true` where the program negated it): the field whose gradient is the normal there.
#[inline]
pub fn run(prog: &[Op], slots: &[f32]) -> (f32, u8, bool) {
    if prog.len() <= 15 {
        return run_with::<8>(prog, slots);
    }
    run_with::<MAX_STACK>(prog, slots)
}

#[inline(always)]
fn run_with<const N: usize>(prog: &[Op], slots: &[f32]) -> (f32, u8, bool) {
    // Value, deciding slot and negation in three stacks, not one of tuples: a tuple written
    // field by field and read back whole stalls on store forwarding.
    let mut value = [0.0f32; N];
    let mut slot_of = [0u8; N];
    let mut negated = [false; N];
    let mut sp = 0;
    for &op in prog {
        match op {
            Op::MIN | Op::MAX => {
                sp -= 1;
                let (a, b) = (value[sp - 1], value[sp]);
                let take_b = if op == Op::MIN { b < a } else { b > a };
                if take_b {
                    value[sp - 1] = b;
                    slot_of[sp - 1] = slot_of[sp];
                    negated[sp - 1] = negated[sp];
                }
            }
            Op::NEG => {
                value[sp - 1] = -value[sp - 1];
                negated[sp - 1] = !negated[sp - 1];
            }
            Op(slot) => {
                value[sp] = slots[slot as usize];
                slot_of[sp] = slot;
                negated[sp] = false;
                sp += 1;
            }
        }
    }
    (value[0], slot_of[0], negated[0])
}

/// A cell program in the short forms most cells have: `±slot`, and `±min(±a, ±b)` or
/// `±max(±a, ±b)` (`true`: negated). The lane sampler runs these straight rather than through
/// its interpreter, whose branch per op is mispredicted wherever cells of different programs
/// follow each other, with the same operations in the same order, so that the results are
/// the interpreter's bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Short {
    One {
        slot: usize,
        neg: bool,
    },
    Two {
        a: usize,
        b: usize,
        neg_a: bool,
        neg_b: bool,
        neg: bool,
        max: bool,
    },
    /// Anything longer: the interpreter.
    Program,
}

impl Short {
    /// The form of `prog`, whose slots are below `slots`.
    pub fn new(prog: &[Op], slots: usize) -> Short {
        // An operand: a slot the cell has, negated or not.
        let operand = |i: &mut usize| -> Option<(usize, bool)> {
            let s = prog.get(*i)?.slot().filter(|&s| s < slots)?;
            *i += 1;
            let neg = prog.get(*i) == Some(&Op::NEG);
            *i += neg as usize;
            Some((s, neg))
        };
        let mut i = 0;
        let Some((a, neg_a)) = operand(&mut i) else {
            return Short::Program;
        };
        if i == prog.len() {
            return Short::One {
                slot: a,
                neg: neg_a,
            };
        }
        let Some((b, neg_b)) = operand(&mut i) else {
            return Short::Program;
        };
        let max = match prog.get(i) {
            Some(&Op::MIN) => false,
            Some(&Op::MAX) => true,
            _ => return Short::Program,
        };
        let neg = prog.get(i + 1) == Some(&Op::NEG);
        if i + 1 + neg as usize != prog.len() {
            return Short::Program;
        }
        Short::Two {
            a,
            b,
            neg_a,
            neg_b,
            neg,
            max,
        }
    }
}

/// The value only: what the sample loop needs.
#[inline]
pub fn run_value(prog: &[Op], slots: &[f32]) -> f32 {
    if let [Op(s)] = prog {
        return slots[*s as usize];
    }
    // A postfix program of n ops needs at most (n + 1) / 2 stack slots: short programs get a
    // short stack, cheaper to set up per sample.
    if prog.len() <= 15 {
        return run_value_with::<8>(prog, slots);
    }
    run_value_with::<MAX_STACK>(prog, slots)
}

#[inline(always)]
fn run_value_with<const N: usize>(prog: &[Op], slots: &[f32]) -> f32 {
    let mut stack = [0.0f32; N];
    let mut sp = 0;
    for &op in prog {
        match op {
            Op::MIN => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1].min(stack[sp]);
            }
            Op::MAX => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1].max(stack[sp]);
            }
            Op::NEG => stack[sp - 1] = -stack[sp - 1],
            Op(slot) => {
                stack[sp] = slots[slot as usize];
                sp += 1;
            }
        }
    }
    stack[0]
}

/// A lower bound on a cell program's value where each slot `s` lies in `[lo[s], hi[s]]`: its
/// interval extension (min, max and negation are monotone), lower end only.
#[inline]
pub fn run_lower(prog: &[Op], lo: &[f32], hi: &[f32]) -> f32 {
    if let [Op(s)] = prog {
        return lo[*s as usize];
    }
    let mut stack = [(0.0f32, 0.0f32); MAX_STACK];
    let mut sp = 0;
    for &op in prog {
        match op {
            Op::MIN | Op::MAX => {
                sp -= 1;
                let ((a, b), (c, d)) = (stack[sp - 1], stack[sp]);
                stack[sp - 1] = if op == Op::MIN {
                    (a.min(c), b.min(d))
                } else {
                    (a.max(c), b.max(d))
                };
            }
            Op::NEG => stack[sp - 1] = (-stack[sp - 1].1, -stack[sp - 1].0),
            Op(slot) => {
                stack[sp] = (lo[slot as usize], hi[slot as usize]);
                sp += 1;
            }
        }
    }
    stack[0].0
}

struct Parser<'a> {
    src: &'a [u8],
    pos: usize,
    names: &'a [String],
    depth: usize,
}

impl Parser<'_> {
    fn err(&self, msg: String) -> ParseError {
        ParseError { at: self.pos, msg }
    }

    fn skip_ws(&mut self) {
        while self.pos < self.src.len() && self.src[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.src.get(self.pos).copied()
    }

    fn union(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.inter()?;
        while self.peek() == Some(b'|') {
            self.pos += 1;
            e = Expr::Union(Box::new(e), Box::new(self.inter()?));
        }
        Ok(e)
    }

    fn inter(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.unary()?;
        loop {
            match self.peek() {
                Some(b'&') => {
                    self.pos += 1;
                    e = Expr::Inter(Box::new(e), Box::new(self.unary()?));
                }
                Some(b'-') => {
                    self.pos += 1;
                    e = Expr::Diff(Box::new(e), Box::new(self.unary()?));
                }
                _ => return Ok(e),
            }
        }
    }

    fn unary(&mut self) -> Result<Expr, ParseError> {
        self.depth += 1;
        if self.depth > MAX_STACK {
            return Err(self.err(format!("expression nests deeper than {MAX_STACK} levels")));
        }
        let e = match self.peek() {
            Some(b'!') => {
                self.pos += 1;
                Expr::Not(Box::new(self.unary()?))
            }
            Some(b'(') => {
                self.pos += 1;
                let e = self.union()?;
                if self.peek() != Some(b')') {
                    return Err(self.err("expected ')'".into()));
                }
                self.pos += 1;
                e
            }
            Some(c) if c.is_ascii_alphanumeric() || c == b'_' => {
                let start = self.pos;
                while self.pos < self.src.len()
                    && (self.src[self.pos].is_ascii_alphanumeric() || self.src[self.pos] == b'_')
                {
                    self.pos += 1;
                }
                let name = std::str::from_utf8(&self.src[start..self.pos]).expect("ASCII");
                match self.names.iter().position(|n| n == name) {
                    Some(i) => Expr::Field(i),
                    None => {
                        return Err(ParseError {
                            at: start,
                            msg: format!(
                                "'{name}' is not a field (fields: {})",
                                self.names.join(", ")
                            ),
                        });
                    }
                }
            }
            Some(c) => {
                return Err(self.err(format!(
                    "expected a field name, '!' or '(', found '{}'",
                    c as char
                )));
            }
            None => return Err(self.err("expected a field name, '!' or '(' at the end".into())),
        };
        self.depth -= 1;
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn precedence() {
        let n = names(&["a", "b", "c"]);
        let e = Expr::parse("a | b & !c", &n).unwrap();
        assert_eq!(e.display(&n).to_string(), "(a | (b & !c))");
        let e = Expr::parse("a - b - c", &n).unwrap();
        assert_eq!(e.display(&n).to_string(), "((a - b) - c)");
        let e = Expr::parse("(a | b) - c", &n).unwrap();
        assert_eq!(e.display(&n).to_string(), "((a | b) - c)");
    }

    #[test]
    fn errors_name_the_position() {
        let n = names(&["a", "b"]);
        assert_eq!(Expr::parse("a | zz", &n).unwrap_err().at, 4);
        assert!(Expr::parse("a |", &n).is_err());
        assert!(Expr::parse("(a", &n).is_err());
        assert!(Expr::parse("a b", &n).is_err());
        let deep = format!("{}a{}", "(".repeat(100), ")".repeat(100));
        assert!(Expr::parse(&deep, &n).is_err());
    }

    #[test]
    fn program_matches_tree() {
        let n = names(&["a", "b", "c"]);
        let e = Expr::parse("!(a - b) | c & a", &n).unwrap();
        let mut slots = vec![];
        e.fields(&mut slots);
        let mut prog = vec![];
        e.compile(&slots, &mut prog);
        let mut state = 12345u32;
        for _ in 0..1000 {
            let mut v = [0.0f32; 3];
            for x in &mut v {
                state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                *x = (state >> 8) as f32 / (1 << 24) as f32 * 2.0 - 1.0;
            }
            let sv: Vec<f32> = slots.iter().map(|&s| v[s]).collect();
            assert_eq!(run_value(&prog, &sv), e.eval(&v));
            let (val, slot, neg) = run(&prog, &sv);
            assert_eq!(val, e.eval(&v));
            assert_eq!(
                if neg {
                    -sv[slot as usize]
                } else {
                    sv[slot as usize]
                },
                val
            );
        }
    }
}

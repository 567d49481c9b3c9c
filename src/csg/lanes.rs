//! CSG programs on lanes: the 8-lane twins of the scalar interpreter's `run_value` and `run`,
//! in their operation order and with their ties (the left operand), so that every lane gives
//! the scalar result bit for bit.

use super::{MAX_STACK, Op};
use crate::simd::{F8, lt, select, splat};

/// Per lane, the slot that decides a cell program's value (as a float) and whether the
/// program negates it: the twin of `csg::run`, whose ties keep the left operand.
#[inline]
pub fn decider8(prog: &[Op], slots: &[F8]) -> (F8, F8) {
    // As in `run8`: short programs get a short stack.
    if prog.len() <= 15 {
        return decider8_with::<8>(prog, slots);
    }
    decider8_with::<MAX_STACK>(prog, slots)
}

#[inline(always)]
fn decider8_with<const N: usize>(prog: &[Op], slots: &[F8]) -> (F8, F8) {
    let mut value = [splat(0.0); N];
    let mut slot = [splat(0.0); N];
    let mut negated = [splat(0.0); N];
    let mut sp = 0;
    for &op in prog {
        match op {
            Op::MIN | Op::MAX => {
                sp -= 1;
                let (a, b) = (value[sp - 1], value[sp]);
                let take_b = if op == Op::MIN { lt(b, a) } else { lt(a, b) };
                value[sp - 1] = select(take_b, b, a);
                slot[sp - 1] = select(take_b, slot[sp], slot[sp - 1]);
                negated[sp - 1] = select(take_b, negated[sp], negated[sp - 1]);
            }
            Op::NEG => {
                value[sp - 1] = -value[sp - 1];
                negated[sp - 1] = !negated[sp - 1];
            }
            Op(s) => {
                value[sp] = slots[s as usize];
                slot[sp] = splat(s as f32);
                negated[sp] = splat(0.0);
                sp += 1;
            }
        }
    }
    (slot[0], negated[0])
}

/// A cell program on lanes: the twin of `csg::run_value`.
#[inline]
pub fn run8(prog: &[Op], slots: &[F8]) -> F8 {
    if let [Op(s)] = prog {
        return slots[*s as usize];
    }
    // A postfix program of n ops needs at most (n + 1) / 2 stack slots: short programs get a
    // short stack, which is cheaper to set up per sample.
    if prog.len() <= 15 {
        return run8_with::<8>(prog, slots);
    }
    run8_with::<MAX_STACK>(prog, slots)
}

#[inline(always)]
fn run8_with<const N: usize>(prog: &[Op], slots: &[F8]) -> F8 {
    let mut stack = [splat(0.0); N];
    let mut sp = 0;
    for &op in prog {
        match op {
            // Node values are finite (loaders refuse NaN), and so are interpolated values in
            // the lanes that are read: the plain min and max agree with the scalar twin there.
            Op::MIN => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1].fast_min(stack[sp]);
            }
            Op::MAX => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1].fast_max(stack[sp]);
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

//! Element-wise evaluation of a scalar model function over numpy-broadcast inputs.
//!
//! The inputs are broadcast with numpy's rules (trailing axes equal or 1), walked in lockstep
//! with [`Zip`] — which picks the memory order, so Fortran-ordered or strided inputs
//! cost no copy — and written into one owned `[K, shape…]` array, handed to numpy without a
//! copy. Runs without the GIL; the caller wraps it in `py.detach`.

use fourbar_core::ModelError;
use numpy::ndarray::{ArrayD, ArrayViewD, Axis, Dimension, FoldWhile, IxDyn, Zip};

use crate::error::Error;

/// The broadcast shape of `shapes` under numpy's rules.
///
/// # Errors
/// [`Error::Broadcast`] when two shapes disagree on an axis where neither is 1.
pub fn broadcast_shape(shapes: &[&[usize]]) -> Result<Vec<usize>, Error> {
    let ndim = shapes.iter().map(|s| s.len()).max().unwrap_or(0);
    let mut out = vec![1_usize; ndim];
    for s in shapes {
        let offset = ndim - s.len();
        for (k, &n) in s.iter().enumerate() {
            let o = &mut out[offset + k];
            if *o == 1 {
                *o = n;
            } else if n != 1 && n != *o {
                return Err(Error::Broadcast {
                    shapes: shapes.iter().map(|s| s.to_vec()).collect(),
                });
            }
        }
    }
    Ok(out)
}

/// Evaluates `f` at every element of the broadcast `inputs` (at most 3), returning `K` results
/// per element stacked as an array of shape `[K, broadcast shape…]`; stops at the first
/// non-finite input or model error and reports its multi-index.
///
/// # Errors
/// [`Error::Broadcast`], [`Error::NonFinite`] or [`Error::Model`].
pub fn evaluate<const N: usize, const K: usize>(
    names: [&'static str; N],
    inputs: [ArrayViewD<'_, f64>; N],
    f: impl Fn([f64; N]) -> Result<[f64; K], ModelError>,
) -> Result<ArrayD<f64>, Error> {
    const { assert!(N >= 1 && N <= 3, "evaluate takes 1 to 3 inputs") };
    let shapes: Vec<&[usize]> = inputs.iter().map(|a| a.shape()).collect();
    let shape = broadcast_shape(&shapes)?;
    // Unused input slots are filled with a 0-d array broadcast to the full shape (stride 0).
    let pad = ArrayD::<f64>::zeros(IxDyn(&[]));
    let pad_view = pad.view();
    let mut views = Vec::with_capacity(3);
    for k in 0..3 {
        let v = inputs.get(k).unwrap_or(&pad_view);
        let b = v.broadcast(IxDyn(&shape)).ok_or_else(|| Error::Broadcast {
            shapes: shapes.iter().map(|s| s.to_vec()).collect(),
        })?;
        views.push(b);
    }
    let mut full = Vec::with_capacity(shape.len() + 1);
    full.push(K);
    full.extend_from_slice(&shape);
    let mut out = ArrayD::<f64>::zeros(IxDyn(&full));
    let (v0, v1, v2) = (&views[0], &views[1], &views[2]);
    let gather = |a: f64, b: f64, c: f64| -> [f64; N] {
        let all = [a, b, c];
        core::array::from_fn(|i| all[i])
    };
    let failed = Zip::from(out.lanes_mut(Axis(0)))
        .and(v0)
        .and(v1)
        .and(v2)
        .fold_while(false, |_, mut lane, &a, &b, &c| {
            let x = gather(a, b, c);
            match x.iter().all(|v| v.is_finite()).then(|| f(x)) {
                Some(Ok(y)) => {
                    for (o, v) in lane.iter_mut().zip(y) {
                        *o = v;
                    }
                    FoldWhile::Continue(false)
                }
                _ => FoldWhile::Done(true),
            }
        })
        .into_inner();
    if failed {
        // Zip walks in memory order; report the first failing element in logical (C) order,
        // found by a second, slower pass that runs only on this error path.
        for ((index, &a), (&b, &c)) in v0.indexed_iter().zip(v1.iter().zip(v2.iter())) {
            let x = gather(a, b, c);
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    name: names[i],
                    index: index.slice().to_vec(),
                    value: x[i],
                });
            }
            if let Err(source) = f(x) {
                return Err(Error::Model {
                    source,
                    index: index.slice().to_vec(),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use numpy::ndarray::{Array, arr0, arr1, arr2};

    #[test]
    fn broadcast_follows_numpy_rules() {
        assert_eq!(broadcast_shape(&[&[3, 1], &[4]]).unwrap(), vec![3, 4]);
        assert_eq!(broadcast_shape(&[&[], &[2, 5]]).unwrap(), vec![2, 5]);
        assert_eq!(broadcast_shape(&[&[0], &[1]]).unwrap(), vec![0]);
        assert!(broadcast_shape(&[&[3], &[4]]).is_err());
    }

    #[test]
    fn evaluates_broadcast_grid_in_logical_order() {
        let a = arr2(&[[1.0], [2.0], [3.0]]).into_dyn();
        let b = arr1(&[10.0, 20.0]).into_dyn();
        let out = evaluate(["a", "b"], [a.view(), b.view()], |[x, y]| {
            Ok([x + y, x * y])
        })
        .unwrap();
        assert_eq!(out.shape(), &[2, 3, 2]);
        assert_eq!(out[[0, 2, 1]], 23.0);
        assert_eq!(out[[1, 1, 0]], 20.0);
    }

    #[test]
    fn fortran_order_input_pairs_correctly() {
        let a = Array::from_shape_vec((2, 3), (0..6).map(f64::from).collect()).unwrap();
        let at = a.t().to_owned(); // logical (3, 2), memory in the other order than a view
        let aft = a.t(); // (3, 2) Fortran-ordered view
        let s = arr0(1.0).into_dyn();
        let out_c = evaluate(["x", "s"], [at.view().into_dyn(), s.view()], |[x, s]| {
            Ok([x + s])
        })
        .unwrap();
        let out_f = evaluate(["x", "s"], [aft.into_dyn(), s.view()], |[x, s]| Ok([x + s])).unwrap();
        assert_eq!(out_c, out_f);
        assert_eq!(out_f[[0, 2, 1]], a[[1, 2]] + 1.0);
    }

    #[test]
    fn reports_first_non_finite_element_with_its_index() {
        let a = arr2(&[[1.0, 2.0], [f64::NAN, 4.0]]).into_dyn();
        let err = evaluate(["theta1_rad"], [a.view()], |[x]| Ok([x])).unwrap_err();
        assert!(matches!(
            err,
            Error::NonFinite { name: "theta1_rad", ref index, .. } if index == &[1, 0]
        ));
        assert!(err.to_string().starts_with("theta1_rad[1, 0] is NaN"));
    }

    #[test]
    fn model_errors_carry_the_index() {
        let a = arr1(&[0.0, 1.0, 2.0]).into_dyn();
        let err = evaluate(["t"], [a.view()], |[x]| {
            if x > 1.5 {
                Err(ModelError::Unreachable { theta1_rad: x })
            } else {
                Ok([x])
            }
        })
        .unwrap_err();
        assert_eq!(
            err,
            Error::Model {
                source: ModelError::Unreachable { theta1_rad: 2.0 },
                index: vec![2]
            }
        );
    }
}

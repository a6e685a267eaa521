//! The collection pipeline: operators of every shape relative to a base, intrinsic and
//! extrinsic, and the shape space (spec §2.5, §3.6, §3.11 item 1).
#![allow(clippy::unwrap_used)]

mod common;

use common::{deform, max_diff, rigid};
use faer::Mat;
use opsurf_mesh_io::generate::perturbed_icosphere;
use opsurf_shape_diff::collection::{CollectionOptions, Stage, analyse};
use opsurf_shape_diff::{Error, OffsetRule};
use std::cell::RefCell;

#[test]
fn collection_operators_and_shape_space() {
    let base = perturbed_icosphere(2, 0.08, 21);
    let bend = |a: f64| move |p: [f64; 3]| [p[0], p[1] * (1.0 + a * p[0]), p[2] + a * p[0] * p[0]];
    let shapes = vec![
        base.clone(),
        deform(&base, bend(0.1)),
        deform(&base, bend(0.2)),
        deform(&base, bend(0.3)),
        deform(&deform(&base, bend(0.2)), rigid),
    ];
    let k = 15;
    let options =
        CollectionOptions { k, offset: Some(OffsetRule::default()), ..CollectionOptions::default() };
    let stages = RefCell::new(Vec::new());
    let out = analyse(&base, &shapes, &options, &|s| stages.borrow_mut().push(s)).unwrap();
    assert_eq!(stages.borrow().first(), Some(&Stage::Basis));
    assert!(stages.borrow().contains(&Stage::Shape { done: 5, count: 5 }));
    let eye = Mat::<f64>::identity(k, k);
    // The base against itself: V = I, D_C = diag(0, 1, …), V^E = I, R = Λ.
    let o = &out.operators[0];
    assert!(max_diff(o.area.as_ref(), eye.as_ref()) <= 1e-9);
    assert!(max_diff(o.area_offset.as_ref().unwrap().as_ref(), eye.as_ref()) <= 1e-9);
    for i in 0..k {
        assert!((o.conformal_l2[(i, i)] - out.basis.Lambda[i]).abs() <= 1e-8 * out.basis.Lambda[k - 1]);
    }
    // The rigid copy equals shape 2 in every operator and in both embeddings.
    let (a, b) = (&out.operators[2], &out.operators[4]);
    for (x, y) in [(&a.area, &b.area), (&a.conformal, &b.conformal), (&a.conformal_l2, &b.conformal_l2)] {
        assert!(max_diff(x.as_ref(), y.as_ref()) <= 1e-11);
    }
    let (ae, be) = (a.area_offset.as_ref().unwrap(), b.area_offset.as_ref().unwrap());
    assert!(max_diff(ae.as_ref(), be.as_ref()) <= 1e-11);
    for p in [&out.pca_intrinsic, out.pca_extrinsic.as_ref().unwrap()] {
        let scale = (0..5).fold(0.0f64, |m, i| m.max(p.coords[(i, 0)].abs()));
        for c in 0..2 {
            assert!((p.coords[(2, c)] - p.coords[(4, c)]).abs() <= 1e-9 * scale);
        }
        // A one-parameter family: the first coordinate is monotone along the bend amount.
        let c: Vec<f64> = (0..4).map(|i| p.coords[(i, 0)]).collect();
        let s = (c[3] - c[0]).signum();
        assert!(c.windows(2).all(|w| s * (w[1] - w[0]) > 0.0), "{c:?}");
    }
    let info = out.offset.unwrap();
    assert_eq!(info.halvings, 0);
    // Wrong connectivity and bad sizes are errors.
    let other = perturbed_icosphere(1, 0.08, 21);
    assert!(matches!(
        analyse(&base, &[other.clone(), other], &options, &|_| {}),
        Err(Error::ShapeMismatch { .. })
    ));
    let big = CollectionOptions { k: 10_000, ..options.clone() };
    assert!(matches!(analyse(&base, &shapes, &big, &|_| {}), Err(Error::BadSize { .. })));
    assert!(matches!(analyse(&base, &shapes[..1], &options, &|_| {}), Err(Error::BadSize { .. })));
}

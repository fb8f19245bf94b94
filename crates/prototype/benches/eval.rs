//! One evaluation of a model: positions (Newton from the continuation table), velocity and
//! acceleration ratios, M̄ and F̄ (`Model::reduced`), for the imported thesis robot beside the
//! hand-derived `FourBarModel`, and for the imported slider-crank. Inputs sweep the turn so
//! that the table lookup and Newton see varied angles.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fourbar_core::{FourBarModel, Model};

fn example(name: &str) -> String {
    format!("{}/../../examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn sweep<M: Model>(c: &mut Criterion, name: &str, model: &M) {
    let mut th = 0.0f64;
    c.bench_function(name, |b| {
        b.iter(|| {
            th += 0.0137;
            if th > 6.3 {
                th -= 6.3;
            }
            black_box(model.reduced(black_box(th), black_box(3.0)).unwrap())
        });
    });
}

fn bench(c: &mut Criterion) {
    let imported = prototype::load(example("fourbar.urdf")).unwrap();
    let slider = prototype::load(example("slider_crank.urdf")).unwrap();
    let hand = FourBarModel::thesis();
    sweep(c, "reduced/imported fourbar.urdf", &imported);
    sweep(c, "reduced/hand FourBarModel", &hand);
    sweep(c, "reduced/imported slider_crank.urdf", &slider);
    c.bench_function(
        "load/fourbar.urdf (parse, assemble, continuation table)",
        |b| {
            b.iter(|| black_box(prototype::load(example("fourbar.urdf")).unwrap()));
        },
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);

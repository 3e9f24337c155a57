//! Fuzzes the NumPy archive reader (`facecorpus::io::npz::parse`, and
//! through it `io::npy::parse`): no panic, every accepted array holds as
//! many values as its shape says, and an accepted archive written back
//! (as float64) reads as the same arrays. Accepted archives also go
//! through the shape-model reader (`shape_model::file::from_arrays`): no
//! panic, and a model it accepts is consistent (one vertex index per mean
//! point, every component as long as the mean, triangle corners below V).
#![no_main]

use facecorpus::io::npz::{self, Array, Values};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("/nonexistent-facecorpus-fuzz/model.npz");
    if let Ok(arrays) = npz::parse(data, path) {
        let rigid = facecorpus::geometry::tps::Alignment::Rigid;
        if let Ok(m) = facecorpus::shape_model::file::from_arrays(path.into(), &arrays, rigid, None)
        {
            let nv = m.model.mean.len();
            assert_eq!(m.vertices.len(), nv);
            assert_eq!(m.model.components.len(), m.model.variances.len());
            assert!(m.model.components.iter().all(|u| u.len() == nv));
            assert!(m.triangles.iter().flatten().all(|&c| (c as usize) < nv));
        }
        let again: Vec<Array> = arrays
            .iter()
            .map(|(name, a)| {
                assert_eq!(a.shape.iter().product::<usize>(), a.data.len(), "{name}");
                Array {
                    name: name.clone(),
                    shape: a.shape.clone(),
                    values: Values::F64(a.data.clone()),
                }
            })
            .collect();
        // Names too long to take `.npy` once more are refused by the writer.
        if arrays.iter().any(|(n, _)| n.len() > 65_531) {
            return;
        }
        let bytes = npz::npz_bytes(&again).expect("accepted arrays write");
        let back = npz::parse(&bytes, path).expect("a written archive reads");
        assert_eq!(back.len(), arrays.len());
        for ((n1, a1), (n2, a2)) in arrays.iter().zip(&back) {
            assert_eq!(n1, n2);
            assert_eq!(a1.shape, a2.shape);
            let same = a1
                .data
                .iter()
                .zip(&a2.data)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{n1}");
        }
    }
});

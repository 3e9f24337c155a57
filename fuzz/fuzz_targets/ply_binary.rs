//! Fuzzes the binary PLY reader. The first byte chooses: even, the rest is
//! a whole file (seeds: binary little- and big-endian PLY); odd, the rest is
//! the body after one of a few fixed binary headers (MeshLab's layout with
//! normals, colours, a texcoord list and flags; doubles and a uint list;
//! big-endian tristrips), so that mutations reach the element data rather
//! than break the header.
#![no_main]

use facecorpus::io::Format;
use libfuzzer_sys::fuzz_target;

const HEADERS: [&str; 3] = [
    "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
     property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
     property uchar green\nproperty uchar blue\nproperty uchar alpha\nelement face 2\n\
     property list uchar int vertex_indices\nproperty list uchar float texcoord\nproperty int flags\n\
     end_header\n",
    "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n\
     property double z\nproperty float red\nproperty float green\nproperty float blue\n\
     element face 2\nproperty list uint uint vertex_index\nend_header\n",
    "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty short x\nproperty short y\n\
     property short z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n",
];

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    if mode % 2 == 0 {
        facecorpus_fuzz::check_mesh(rest, "scan.ply", Format::Ply);
    } else {
        let mut file = HEADERS[(mode as usize / 2) % HEADERS.len()].as_bytes().to_vec();
        file.extend_from_slice(rest);
        facecorpus_fuzz::check_mesh(&file, "scan.ply", Format::Ply);
    }
});

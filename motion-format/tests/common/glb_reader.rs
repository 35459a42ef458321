//! A minimal GLB reader for the tests: parses the container, reads accessors
//! and evaluates node world transforms from the rest TRS and the animation's
//! samples at a keyframe. Independent of the writer's code.

use glam::{Mat4, Quat, Vec3};
use serde_json::Value;

pub struct Glb {
    pub json: Value,
    pub bin: Vec<u8>,
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

impl Glb {
    pub fn parse(bytes: &[u8]) -> Glb {
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!(u32_at(bytes, 4), 2);
        assert_eq!(u32_at(bytes, 8) as usize, bytes.len());
        let json_len = u32_at(bytes, 12) as usize;
        assert_eq!(&bytes[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        let bin_at = 20 + json_len;
        let bin_len = u32_at(bytes, bin_at) as usize;
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
        let bin = bytes[bin_at + 8..bin_at + 8 + bin_len].to_vec();
        assert_eq!(bin_at + 8 + bin_len, bytes.len());
        Glb { json, bin }
    }

    /// The raw bytes, component size and components per element of an accessor.
    fn accessor_bytes(&self, index: usize) -> (&[u8], usize, usize, usize) {
        let a = &self.json["accessors"][index];
        let view = &self.json["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        assert!(view.get("byteStride").is_none());
        let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize
            + a["byteOffset"].as_u64().unwrap_or(0) as usize;
        let components = match a["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            other => panic!("type {other}"),
        };
        let size = match a["componentType"].as_u64().unwrap() {
            5126 | 5125 => 4,
            5123 => 2,
            5121 => 1,
            other => panic!("componentType {other}"),
        };
        let count = a["count"].as_u64().unwrap() as usize;
        (
            &self.bin[offset..offset + count * components * size],
            size,
            components,
            count,
        )
    }

    pub fn floats(&self, index: usize) -> Vec<f32> {
        let (bytes, size, _, _) = self.accessor_bytes(index);
        assert_eq!(size, 4);
        bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    pub fn uints(&self, index: usize) -> Vec<u32> {
        let (bytes, size, _, _) = self.accessor_bytes(index);
        match size {
            1 => bytes.iter().map(|&b| u32::from(b)).collect(),
            2 => bytes
                .chunks_exact(2)
                .map(|b| u32::from(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
            _ => bytes
                .chunks_exact(4)
                .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
                .collect(),
        }
    }

    pub fn node_index(&self, name: &str) -> usize {
        self.json["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .position(|n| n["name"] == name)
            .unwrap()
    }

    fn rest_trs(&self, node: usize) -> (Vec3, Quat) {
        let n = &self.json["nodes"][node];
        assert!(n.get("matrix").is_none() && n.get("scale").is_none());
        let f = |v: &Value| v.as_f64().unwrap() as f32;
        let t = n
            .get("translation")
            .map_or(Vec3::ZERO, |t| Vec3::new(f(&t[0]), f(&t[1]), f(&t[2])));
        let r = n.get("rotation").map_or(Quat::IDENTITY, |r| {
            Quat::from_xyzw(f(&r[0]), f(&r[1]), f(&r[2]), f(&r[3]))
        });
        (t, r)
    }

    /// The shared animation time accessor's values.
    pub fn times(&self) -> Vec<f32> {
        let anim = &self.json["animations"][0];
        self.floats(anim["samplers"][0]["input"].as_u64().unwrap() as usize)
    }

    /// World matrix of every node at keyframe `frame` of animation 0.
    pub fn world_at(&self, frame: usize) -> Vec<Mat4> {
        let nodes = self.json["nodes"].as_array().unwrap();
        let mut local: Vec<(Vec3, Quat)> = (0..nodes.len()).map(|i| self.rest_trs(i)).collect();
        let anim = &self.json["animations"][0];
        for channel in anim["channels"].as_array().unwrap() {
            let sampler = &anim["samplers"][channel["sampler"].as_u64().unwrap() as usize];
            assert_eq!(sampler["interpolation"], "LINEAR");
            let values = self.floats(sampler["output"].as_u64().unwrap() as usize);
            let node = channel["target"]["node"].as_u64().unwrap() as usize;
            match channel["target"]["path"].as_str().unwrap() {
                "translation" => {
                    local[node].0 = Vec3::from_slice(&values[frame * 3..frame * 3 + 3])
                }
                "rotation" => local[node].1 = Quat::from_slice(&values[frame * 4..frame * 4 + 4]),
                other => panic!("unexpected path {other}"),
            }
        }
        let mut world = vec![Mat4::IDENTITY; nodes.len()];
        fn visit(
            node: usize,
            parent: Mat4,
            nodes: &[Value],
            local: &[(Vec3, Quat)],
            world: &mut [Mat4],
        ) {
            let (t, r) = local[node];
            world[node] = parent * Mat4::from_rotation_translation(r, t);
            if let Some(children) = nodes[node]["children"].as_array() {
                for c in children {
                    visit(
                        c.as_u64().unwrap() as usize,
                        world[node],
                        nodes,
                        local,
                        world,
                    );
                }
            }
        }
        for root in self.json["scenes"][0]["nodes"].as_array().unwrap() {
            visit(
                root.as_u64().unwrap() as usize,
                Mat4::IDENTITY,
                nodes,
                &local,
                &mut world,
            );
        }
        world
    }
}

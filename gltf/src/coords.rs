//! Contract 1's camera coordinates to glTF's.
//!
//! Contract 1 (OpenNI's real-world coordinates): millimetres, origin at the depth
//! camera's centre of projection, X to the right of the image, Y up, Z away from the
//! camera along the optical axis. With X right and Y up, Z pointing *away from* the viewer
//! makes it a left-handed frame.
//!
//! glTF 2.0: metres, right-handed, +Y up. The conversion is one mirror and one unit change:
//!
//! `(X, Y, Z) mm  ↦  (x, y, z) m = (X / 1000, Y / 1000, −Z / 1000)`
//!
//! so the sensor sits at glTF's origin looking along −Z with +X to its right and +Y up —
//! exactly a glTF camera node with no rotation — and a shopper facing the sensor stands at
//! negative z facing +z, which is glTF's "front of an asset". The mirror reverses the
//! winding of every triangle (a surface counter-clockwise seen from outside in contract 1's
//! numbers is clockwise in glTF's), so triangles are written with two corners swapped.

/// Millimetres per glTF metre.
pub const MM_PER_M: f32 = 1000.0;

/// A point in contract 1's camera coordinates (mm) in glTF's (m).
#[must_use]
pub fn point_to_gltf(p_mm: [f32; 3]) -> [f32; 3] {
    [p_mm[0] / MM_PER_M, p_mm[1] / MM_PER_M, -p_mm[2] / MM_PER_M]
}

/// A direction (a normal, unit or not) in contract 1's camera coordinates in glTF's.
#[must_use]
pub fn direction_to_gltf(d: [f32; 3]) -> [f32; 3] {
    [d[0], d[1], -d[2]]
}

/// A length in mm in glTF's metres.
#[must_use]
pub fn length_to_gltf(mm: f32) -> f32 {
    mm / MM_PER_M
}

/// A triangle of contract 1's winding in glTF's (two corners swapped: the mirror of
/// [`point_to_gltf`] reverses the orientation).
#[must_use]
pub fn triangle_to_gltf(t: [u32; 3]) -> [u32; 3] {
    [t[0], t[2], t[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
    fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    #[test]
    fn the_sensor_s_axes_become_a_gltf_camera_s_axes_in_metres() {
        // 2 m in front of the sensor: glTF's -z (a glTF camera looks along -z).
        assert_eq!(point_to_gltf([0.0, 0.0, 2000.0]), [0.0, 0.0, -2.0]);
        // Right of the image stays +x, up stays +y.
        assert_eq!(point_to_gltf([250.0, 0.0, 0.0]), [0.25, 0.0, 0.0]);
        assert_eq!(point_to_gltf([0.0, -1200.0, 0.0]), [0.0, -1.2, 0.0]);
        assert_eq!(direction_to_gltf([0.0, 0.6, 0.8]), [0.0, 0.6, -0.8]);
        assert_eq!(length_to_gltf(125.0), 0.125);
    }

    #[test]
    fn the_conversion_is_a_mirror_so_windings_are_reversed() {
        // A triangle facing the sensor (its normal towards -Z in contract 1) by the
        // right-hand rule of contract 1's numbers.
        let tri_mm = [
            [0.0, 0.0, 2000.0],
            [0.0, 100.0, 2000.0],
            [100.0, 0.0, 2000.0],
        ];
        let n_mm = cross(sub(tri_mm[1], tri_mm[0]), sub(tri_mm[2], tri_mm[0]));
        assert!(n_mm[2] < 0.0, "{n_mm:?}");
        // In glTF the same triangle, corners swapped, still faces the sensor: its normal
        // points towards the origin (+z from z = -2).
        let [a, b, c] = triangle_to_gltf([0, 1, 2]).map(|i| point_to_gltf(tri_mm[i as usize]));
        let n = cross(sub(b, a), sub(c, a));
        assert!(n[2] > 0.0, "{n:?}");
        assert!(dot(n, direction_to_gltf(n_mm)) > 0.0);
        // Left-handed in, right-handed out: X × Y = Z in glTF's numbers means towards the
        // viewer, where contract 1's Z is away from it.
        let x = point_to_gltf([1000.0, 0.0, 0.0]);
        let y = point_to_gltf([0.0, 1000.0, 0.0]);
        let z_away = point_to_gltf([0.0, 0.0, 1000.0]);
        assert_eq!(cross(x, y), [0.0, 0.0, 1.0]);
        assert_eq!(z_away, [0.0, 0.0, -1.0]);
    }
}

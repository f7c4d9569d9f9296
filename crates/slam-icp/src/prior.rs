//! A term that holds the pose near a predicted one (`RegistrationSettings::
//! prior_translation_weight` and `prior_rotation_weight`).
//!
//! The pose's departure from the prediction is measured at the source origin (the camera of an
//! odometry frame): the rotation about it and its displacement. Each axis is weighted by a
//! fraction of the mean per-axis information the pairs give in that iteration, in the same
//! origin-centred coordinates, so the term is scale-free and matters only along directions the
//! pairs leave loose (a corridor's axis, a rotation about a far wall), where the data's own
//! information is far below its mean.

use nalgebra::{Isometry3, Matrix6, Vector6};

/// Adds the prior to the normal equations `h`, `b` of the left-perturbed pose `pose`
/// (`sum J^T W J`, `sum J^T W r`; see [`crate::linearise`]): the residual is the rotation
/// `log(R R_p^T)` and the displacement `t - t_p` of the source origin from the prediction
/// `predicted`, weighted `rotation_weight` times the mean of `h`'s rotation diagonal (about the
/// source origin) and `translation_weight` times the mean of its translation diagonal. A weight
/// that is not positive leaves its half out; nothing when neither is.
pub fn add_pose_prior(
    h: &mut Matrix6<f64>,
    b: &mut Vector6<f64>,
    pose: &Isometry3<f64>,
    predicted: &Isometry3<f64>,
    rotation_weight: f64,
    translation_weight: f64,
) {
    let positive = |w: f64| if w > 0.0 { w } else { 0.0 };
    let (rotation_weight, translation_weight) = (positive(rotation_weight), positive(translation_weight));
    if rotation_weight == 0.0 && translation_weight == 0.0 {
        return;
    }
    // A left perturbation (w, v) moves the origin c by w x c + v: in origin-centred
    // coordinates (w, d) with d the origin's displacement, v = d + c x w, i.e. the update is
    // `a * (w, d)` with a = [[I, 0], [[c]x, I]], and the prior's Jacobian is a^-1.
    let c = pose.translation.vector;
    let cx = c.cross_matrix();
    let mut a = Matrix6::<f64>::identity();
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&cx);
    let centred = a.transpose() * *h * a;
    let mean =
        |from: usize| (centred[(from, from)] + centred[(from + 1, from + 1)] + centred[(from + 2, from + 2)]) / 3.0;
    let (w_rot, w_trans) = (rotation_weight * mean(0), translation_weight * mean(3));
    if !(w_rot.is_finite() && w_trans.is_finite()) {
        return;
    }
    let w = Matrix6::from_diagonal(&Vector6::new(w_rot, w_rot, w_rot, w_trans, w_trans, w_trans));
    let rot = (pose.rotation * predicted.rotation.inverse()).scaled_axis();
    let shift = c - predicted.translation.vector;
    let r = Vector6::new(rot.x, rot.y, rot.z, shift.x, shift.y, shift.z);
    let mut jacobian = Matrix6::<f64>::identity();
    jacobian.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-cx));
    let jt_w = jacobian.transpose() * w;
    *h += jt_w * jacobian;
    *b += jt_w * r;
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn step(h: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
        -(h.try_inverse().unwrap() * b)
    }

    /// The pose after a left update `(w, v)`.
    fn moved(t: &Isometry3<f64>, d: &Vector6<f64>) -> Isometry3<f64> {
        let dr = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
        Isometry3::from_parts(
            Translation3::from(dr * t.translation.vector + Vector3::new(d[3], d[4], d[5])),
            dr * t.rotation,
        )
    }

    #[test]
    fn alone_it_moves_the_pose_onto_the_prediction_about_a_far_origin() {
        // A camera 40 m from the target's origin, 3 cm or 0.2 deg off its prediction: with the
        // data's information negligible (a weight of 1e6 times it) the step goes onto the
        // prediction, and a pure displacement stays a pure displacement (no rotation about the
        // far target origin).
        let predicted = Isometry3::new(Vector3::new(40.0, 2.0, -5.0), Vector3::new(0.0, 0.3, 0.0));
        let shifted = Isometry3::from_parts(
            Translation3::from(predicted.translation.vector + Vector3::new(0.03, 0.0, -0.01)),
            predicted.rotation,
        );
        let data = Matrix6::<f64>::identity() * 1e-9;
        let (mut h, mut b) = (data, Vector6::zeros());
        add_pose_prior(&mut h, &mut b, &shifted, &predicted, 1e6, 1e6);
        let d = step(&h, &b);
        assert!(Vector3::new(d[0], d[1], d[2]).norm() < 1e-9, "a displacement rotated: {d:?}");
        let after = moved(&shifted, &d);
        assert!((after.translation.vector - predicted.translation.vector).norm() < 1e-7);

        // A turn about the camera: Gauss-Newton steps (first order in the rotation, which the
        // far origin's lever arm makes matter) converge onto the prediction.
        let mut after = predicted * Isometry3::rotation(Vector3::new(0.0, 0.0035, 0.0));
        for _ in 0..3 {
            let (mut h, mut b) = (data, Vector6::zeros());
            add_pose_prior(&mut h, &mut b, &after, &predicted, 1e6, 1e6);
            after = moved(&after, &step(&h, &b));
        }
        let error = predicted.inverse() * after;
        assert!(error.rotation.angle() < 1e-5 && error.translation.vector.norm() < 1e-6, "{error:?}");
    }

    #[test]
    fn a_translation_weight_alone_moves_the_origin_and_keeps_the_rotation() {
        // A camera 40 m out, turned 0.2 rad and displaced 3 cm from its prediction: with the
        // rotation's weight 0 the step puts the camera back on the predicted position and
        // leaves its orientation where the data (neutral about the camera) had it.
        let predicted = Isometry3::new(Vector3::new(40.0, 2.0, -5.0), Vector3::new(0.0, 0.3, 0.0));
        let turned = predicted * Isometry3::rotation(Vector3::new(0.0, 0.2, 0.0));
        let pose = Isometry3::from_parts(
            Translation3::from(turned.translation.vector + Vector3::new(0.03, -0.01, 0.02)),
            turned.rotation,
        );
        let mut uncentre = Matrix6::<f64>::identity();
        uncentre.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-pose.translation.vector.cross_matrix()));
        let data = uncentre.transpose() * uncentre * 1e-9;
        let (mut h, mut b) = (data, Vector6::zeros());
        add_pose_prior(&mut h, &mut b, &pose, &predicted, 0.0, 1e6);
        let after = moved(&pose, &step(&h, &b));
        assert!((after.translation.vector - predicted.translation.vector).norm() < 1e-7, "{after:?}");
        assert!((after.rotation.inverse() * pose.rotation).angle() < 1e-7, "the rotation moved");
    }

    #[test]
    fn it_weighs_in_proportion_to_the_datas_mean_information() {
        // Data that holds every axis equally at its current pose: with weight k the step goes
        // k / (1 + k) of the way to the prediction, whatever the data's scale.
        let predicted = Isometry3::translation(1.0, 0.0, 0.0);
        let pose = Isometry3::identity();
        for scale in [1e-3, 1.0, 1e4] {
            let (mut h, mut b) = (Matrix6::<f64>::identity() * scale, Vector6::zeros());
            add_pose_prior(&mut h, &mut b, &pose, &predicted, 0.25, 0.25);
            let d = step(&h, &b);
            assert!((d[3] - 0.2).abs() < 1e-12 && d.rows(0, 3).norm() < 1e-12, "scale {scale}: {d:?}");
        }
        let (mut h, mut b) = (Matrix6::<f64>::identity(), Vector6::zeros());
        add_pose_prior(&mut h, &mut b, &pose, &predicted, 0.0, 0.0);
        assert_eq!((h, b), (Matrix6::identity(), Vector6::zeros()));
    }
}

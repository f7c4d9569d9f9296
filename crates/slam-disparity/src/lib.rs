//! Disparity from rectified stereo pairs by SAD block matching.

pub mod disparity_image;

pub use disparity_image::DisparityImage;

//! LEMON: coverage path planning for a floor-cleaning robot (thesis chapter C, annex 1).
pub mod bitmap;
pub mod curves;
pub mod error;
pub mod geom;
pub mod hough;
pub mod lanes;
pub mod robot;

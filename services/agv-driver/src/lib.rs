//! transhumus-agv-driver (under construction).

//! transhumus-offroad (under construction).

//! transhumus-granier-serial (under construction).

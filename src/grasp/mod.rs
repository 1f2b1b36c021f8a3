//! Grasp planning and control (being written).

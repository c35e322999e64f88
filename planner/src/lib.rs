//! crossloop planner

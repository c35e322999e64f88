//! crossloop scenarios

//! The simulator as an l2m_core::Environment.

//! `l2m-map`: the global map (Bayes registration, uncertainty, explored mask). Depends on `l2m-core` only.

"""Expert labelling: which tasks make sense on which objects, and the expert's manipulation parameters."""

"""Filter stage: the paper's 6th-order Butterworth low-pass and mean filter on a uniform time
base, gaps bridged or split, quaternions kept sign-continuous and unit
(:mod:`pipeline.filter.filtering`)."""

"""Research: the bench (``socm bench``), the paper's reproduction (``socm reproduce``),
random scenarios, reference allocators and timing. Built on the core; the figures
(:mod:`socm.plots`) and SciPy parts load when used."""

"""The OCP core: a builder on which stages declare their problems, solve strategies, and the
stage registry."""

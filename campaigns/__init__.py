"""Campaign scripts, thin over the jaxsim library (issue 4)."""

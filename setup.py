from setuptools import find_packages, setup

setup(
    name="torchlie",
    version="0.1.0",
    description="Batched Lie-group maths (SO(2), SO(3), SE(2), SE(3), Sim(3)) for PyTorch with closed-form autograd",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    # csrc/ is compiled on first import (torchlie/_cpp.py) against the torch that is installed, so it
    # ships as package data: torchlie/_csrc in a regular install, csrc/ itself in an editable one
    packages=find_packages(include=["torchlie", "torchlie.*"]) + ["torchlie._csrc"],
    package_dir={"torchlie._csrc": "csrc"},
    package_data={"torchlie": ["py.typed"], "torchlie._csrc": ["*.h", "*.cpp", "*.cu"]},
    python_requires=">=3.9",
    # ninja: torch.utils.cpp_extension builds with it; numpy: without it every `import torch` warns
    # "Failed to initialize NumPy" (torch's CPU wheels do not require it) and Tensor.numpy() fails
    install_requires=["torch>=2.4", "ninja", "numpy"],
    extras_require={
        "kinematics": ["pytorch-kinematics>=0.10"],
        "examples": ["pytorch-kinematics>=0.10", "pybullet", "matplotlib", "tqdm"],
        # pytest-xdist: the suite runs on two worker processes (README: -n 2)
        "test": ["pytest>=7", "pytest-xdist>=3", "scipy>=1.8", "numpy", "pytorch-kinematics>=0.10", "pybullet",
                 "matplotlib", "tqdm"],
    },
    license="MIT",
)

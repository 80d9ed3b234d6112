from setuptools import find_packages, setup

package_name = 'ndsmc_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'control', 'PyYAML'],
    extras_require={'test': ['pytest', 'hypothesis']},
    zip_safe=True,
    maintainer='ndsmc maintainers',
    maintainer_email='maintainers@ndsmc.dev',
    description='Neural-observer sliding mode control as a pure Python library.',
    license='Apache-2.0',
    # No setup.cfg script_dir here: ndsmc-sim is a user command, installed to bin/
    # (on PATH once scripts/env.sh is sourced), not a node for `ros2 run`.
    entry_points={
        'console_scripts': [
            'ndsmc-sim = ndsmc_core.cli:main',
            'ndsmc-sweep = ndsmc_core.sweep:main',
        ],
    },
)

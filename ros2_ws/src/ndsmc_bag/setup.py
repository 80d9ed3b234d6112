from setuptools import find_packages, setup

package_name = 'ndsmc_bag'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'rosbags', 'mcap',
                      'mcap-ros2-support'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='ndsmc maintainers',
    maintainer_email='maintainers@ndsmc.dev',
    description='rosbag2 MCAP bags of ndsmc without ROS: the split-part writer, '
                'metadata.yaml, reindex, ndsmc-bag info/reindex/verify, reading the '
                'ndsmc topics of a bag through their layouts.',
    license='Apache-2.0',
    # ndsmc-bag is a user command, installed to bin/ (on PATH with scripts/env.sh).
    entry_points={
        'console_scripts': [
            'ndsmc-bag = ndsmc_bag.bag_cli:main',
        ],
    },
)
